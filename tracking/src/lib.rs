//! `clothfit-tracking`: the OpenCV shell around the core. It reads what cameras recorded
//! (colour frames, calibration files) and turns it into data the core understands:
//! silhouettes, camera parameters and [`Tracks`](clothfit_cloth::tracks::Tracks).
//! Nothing downstream of it links OpenCV: workers receive tracks as data.
