//! A scene with tracks fitted through the service (a coordinator and a worker process, the
//! scene read from its directory as `clothfit submit` reads it) gives the in-process fit, and
//! the tracks do change that fit: they travel with the scene and reach the worker.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use clothfit_cloth::tracks::write_tracks;
use clothfit_coordinator::fit::fit_local;
use clothfit_coordinator::service::{decode_scene, fit_config, fit_result, is_finished};
use clothfit_proto as pb;
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::{bundle_from_dir, scene_id};
use clothfit_tests::cluster::{coordinator_args, free_port, runtime, start, worker_args};
use clothfit_tests::{synth_bundle, truth_tracks};
use tonic::transport::Channel;

const FRAMES: u32 = 8;
const TRACKS: &str = "tracks/reference.json";

fn options() -> pb::JobOptions {
    pb::JobOptions {
        max_evaluations: Some(4),
        ..Default::default()
    }
}

fn local_fit(bundle: &pb::SceneBundle) -> pb::FitResult {
    let data = decode_scene(bundle).expect("scene decodes");
    let outcome = fit_local(
        &data,
        &fit_config(&options()),
        |_| {},
        Arc::new(AtomicBool::new(false)),
    )
    .expect("fits");
    fit_result(&outcome)
}

async fn client(port: u16) -> CoordinatorClient<Channel> {
    let started = Instant::now();
    loop {
        match CoordinatorClient::connect(format!("http://127.0.0.1:{port}")).await {
            Ok(c) => {
                return c
                    .max_decoding_message_size(1 << 30)
                    .max_encoding_message_size(1 << 30)
            }
            Err(e) if started.elapsed() > Duration::from_secs(30) => {
                panic!("cannot reach the coordinator: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
}

async fn service_fit(port: u16, bundle: pb::SceneBundle) -> pb::FitResult {
    let mut c = client(port).await;
    let id = c
        .submit_job(pb::SubmitJobRequest {
            scene: Some(bundle),
            options: Some(options()),
            name: "tracks".into(),
        })
        .await
        .expect("job accepted")
        .into_inner()
        .job_id;
    let started = Instant::now();
    loop {
        let job = c
            .get_job(pb::GetJobRequest { job_id: id.clone() })
            .await
            .expect("job")
            .into_inner();
        if is_finished(job.state) {
            assert_eq!(job.state, pb::JobState::Succeeded as i32, "{}", job.message);
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(180), "job too slow");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    c.get_result(pb::GetResultRequest { job_id: id })
        .await
        .expect("result")
        .into_inner()
        .fit
        .expect("fit in result")
}

#[test]
fn a_tracked_scene_fits_the_same_through_the_service_and_the_tracks_matter() {
    let (dir, plain) = synth_bundle(8, FRAMES);
    let scene = dir.path().join("scene");
    let tracks = truth_tracks(&scene, FRAMES, 12).expect("truth tracks");
    write_tracks(&scene.join(TRACKS), &tracks).expect("tracks written");
    let toml = scene.join("scene.toml");
    let mut text = std::fs::read_to_string(&toml).expect("scene.toml");
    text += &format!("\n[tracking]\ntracks = \"{TRACKS}\"\nstiffness = 10.0\n");
    std::fs::write(&toml, text).expect("scene.toml written");
    let (data, tracked) = bundle_from_dir(&scene).expect("tracked scene loads");
    assert!(data.tracks.is_some());
    assert!(
        tracked.files.iter().any(|f| f.path == TRACKS),
        "the tracks file travels with the scene"
    );
    assert_ne!(scene_id(&tracked), scene_id(&plain));

    let reference = local_fit(&tracked);
    assert_ne!(
        reference.positions,
        local_fit(&plain).positions,
        "the tracks changed nothing"
    );

    let port = free_port();
    let _coordinator = start(
        &coordinator_args(port, &dir.path().join("data"), 5000, 120.0),
        dir.path().join("coordinator.log"),
    );
    let _worker = start(&worker_args(port), dir.path().join("worker.log"));
    let found = runtime().block_on(service_fit(port, tracked));
    assert_eq!(found.fabric, reference.fabric, "fabric");
    assert_eq!(found.frame_errors, reference.frame_errors, "frame errors");
    assert_eq!(found.driven, reference.driven, "driven motion");
    assert_eq!(found.positions, reference.positions, "cloth positions");
}
