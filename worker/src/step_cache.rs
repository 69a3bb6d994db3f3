//! What a worker keeps between frame steps: the start states it was sent or reached, by id,
//! least recently used evicted first past a memory bound; and idle evaluators, so that a step
//! of a fabric seen before does not build its simulator again.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::pipeline::FrameEvaluator;
use clothfit_coordinator::fit::Trial;
use clothfit_coordinator::service::wire::{self, StepInput};
use lru::LruCache;

use crate::scene_cache::LoadedScene;

/// Fabric-and-pose combinations whose idle evaluators are kept.
const EVALUATOR_KEYS: usize = 64;

pub struct StepCache {
    states: Mutex<States>,
    evaluators: Mutex<LruCache<String, Vec<FrameEvaluator>>>,
}

struct States {
    by_id: LruCache<String, Arc<ClothState>>,
    bytes: usize,
    max_bytes: usize,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Nothing panics while holding these locks; a poisoned one still holds consistent data.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn state_bytes(s: &ClothState) -> usize {
    std::mem::size_of_val(s.positions.as_slice()) * 3
}

impl StepCache {
    pub fn new(max_state_bytes: usize) -> StepCache {
        StepCache {
            states: Mutex::new(States {
                by_id: LruCache::unbounded(),
                bytes: 0,
                max_bytes: max_state_bytes,
            }),
            evaluators: Mutex::new(LruCache::new(
                std::num::NonZeroUsize::new(EVALUATOR_KEYS).unwrap_or(std::num::NonZeroUsize::MIN),
            )),
        }
    }

    pub fn state(&self, id: &str) -> Option<Arc<ClothState>> {
        lock(&self.states).by_id.get(id).cloned()
    }

    /// Keeps `state` under `id`, evicting the least recently used others past the bound.
    pub fn keep_state(&self, id: String, state: Arc<ClothState>) {
        let mut states = lock(&self.states);
        let added = state_bytes(&state);
        if let Some(old) = states.by_id.put(id, state) {
            states.bytes -= state_bytes(&old);
        }
        states.bytes += added;
        while states.bytes > states.max_bytes && states.by_id.len() > 1 {
            match states.by_id.pop_lru() {
                Some((_, old)) => states.bytes -= state_bytes(&old),
                None => break,
            }
        }
    }

    /// States held.
    #[cfg(test)]
    pub fn states(&self) -> usize {
        lock(&self.states).by_id.len()
    }

    /// An evaluator for `step`'s fabric, pose and grid in `scene`: an idle one when there
    /// is one.
    pub fn evaluator(
        &self,
        scene_id: &str,
        scene: &LoadedScene,
        step: &StepInput,
    ) -> (String, FrameEvaluator) {
        let trial = Trial {
            coarse: step.coarse,
            untracked: step.untracked,
            unprinted: step.unprinted,
            ..Trial::new(step.fabric, step.pose, 0)
        };
        // Every bit of what the evaluator is built from: a step restores the whole cloth
        // state, so an evaluator reused for the key gives the same bits as a new one.
        let key = format!("{scene_id}/{}", wire::trial_key(&trial));
        let idle = lock(&self.evaluators).get_mut(&key).and_then(Vec::pop);
        let evaluator = idle.unwrap_or_else(|| {
            trial.evaluator(&trial.simulated(&scene.data.scene), &scene.observations)
        });
        (key, evaluator)
    }

    /// Returns an evaluator taken with [`StepCache::evaluator`] for the next step.
    pub fn put_back(&self, key: String, evaluator: FrameEvaluator) {
        let mut idle = lock(&self.evaluators);
        match idle.get_mut(&key) {
            Some(list) => list.push(evaluator),
            None => {
                idle.put(key, vec![evaluator]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clothfit_cloth::math::Vec3;

    #[test]
    fn states_past_the_bound_are_evicted_least_recent_first() {
        let state = || Arc::new(ClothState::at_rest(vec![Vec3::zeros(); 10]));
        let one = state_bytes(&state());
        let cache = StepCache::new(2 * one);
        cache.keep_state("a".into(), state());
        cache.keep_state("b".into(), state());
        assert!(cache.state("a").is_some()); // a is now the most recent
        cache.keep_state("c".into(), state());
        assert_eq!(cache.states(), 2);
        assert!(cache.state("b").is_none());
        assert!(cache.state("a").is_some() && cache.state("c").is_some());
    }
}
