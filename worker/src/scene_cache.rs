//! Loaded scenes by content hash, least recently used evicted first once their estimated
//! memory passes a bound.

use std::sync::{Arc, Mutex};

use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::scene::SceneData;
use lru::LruCache;

/// A scene ready to evaluate.
pub struct LoadedScene {
    pub data: SceneData,
    pub observations: Arc<Observations>,
    /// Estimated bytes held.
    pub bytes: usize,
}

impl LoadedScene {
    pub fn new(data: SceneData) -> LoadedScene {
        let observations = Arc::new(Observations::new(&data));
        // Masks dominate: one bit per pixel, held as observed and as scored silhouettes.
        let bits: usize = data
            .masks
            .iter()
            .flatten()
            .map(|m| m.width() as usize * m.height() as usize)
            .sum();
        let tracks = data.tracks.as_ref().map_or(0, |t| {
            t.len() * std::mem::size_of::<clothfit_cloth::tracks::Observation>()
        });
        LoadedScene {
            data,
            observations,
            // Tracks are held twice too: in the scene data and in the observations.
            bytes: bits / 4 + 2 * tracks,
        }
    }
}

/// The cache.
pub struct SceneCache {
    scenes: Mutex<LruCache<String, Arc<LoadedScene>>>,
    max_bytes: usize,
}

impl SceneCache {
    pub fn new(max_bytes: usize) -> SceneCache {
        SceneCache {
            scenes: Mutex::new(LruCache::unbounded()),
            max_bytes,
        }
    }

    pub fn get(&self, id: &str) -> Option<Arc<LoadedScene>> {
        self.lock().get(id).cloned()
    }

    /// Adds a scene, evicting the least recently used others until the bound holds (the new
    /// scene stays even when it alone is over the bound: it is needed now).
    pub fn insert(&self, id: String, scene: Arc<LoadedScene>) {
        let mut scenes = self.lock();
        scenes.put(id.clone(), scene);
        let mut total: usize = scenes.iter().map(|(_, s)| s.bytes).sum();
        while total > self.max_bytes && scenes.len() > 1 {
            match scenes.peek_lru() {
                Some((lru, _)) if *lru == id => break,
                Some(_) => {}
                None => break,
            }
            if let Some((evicted, s)) = scenes.pop_lru() {
                tracing::info!(scene = %evicted, "evicting a scene from the cache");
                total -= s.bytes;
            }
        }
    }

    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, LruCache<String, Arc<LoadedScene>>> {
        self.scenes.lock().unwrap_or_else(|p| p.into_inner())
    }
}
