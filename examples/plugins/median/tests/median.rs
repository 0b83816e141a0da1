//! The median filter on small depth images, run without a graph
//! (`radarflow_core::testing::run_once`), as docs/plugins.md shows.

use radarflow_core::prelude::*;
use radarflow_core::testing::run_once;
use radarflow_example_median::Median;
use radarflow_kinds::DepthImage;

/// A 3 x 4 image: depths 1..=12 row-major, pixel (1, 1) invalid.
fn image() -> Message {
    let depth: Vec<f32> = (1..=12).map(|d| d as f32).collect();
    let mut valid = vec![1u8; 12];
    valid[5] = 0;
    let header = MessageHeader {
        sequence: 7,
        ..Default::default()
    };
    DepthImage::message(
        header,
        &[0.1, 0.2, 0.3, 0.4],
        &[-0.1, 0.0, 0.1],
        &depth,
        &valid,
    )
}

#[test]
fn each_pixel_takes_the_median_of_the_valid_pixels_in_its_window() {
    let sent = run_once::<Median>(&Params::new(), &[("in", image())]).unwrap();
    assert_eq!(sent.len(), 1);
    let (port, msg) = &sent[0];
    assert_eq!(port, "out");
    assert_eq!(msg.header().sequence, 7, "the header passes through");
    let out = DepthImage::view(msg).unwrap();
    assert_eq!(out.azimuth(), [0.1, 0.2, 0.3, 0.4]);
    // Corner (0, 0): window {1, 2, 5} (6 is invalid) -> 2.
    assert_eq!(out.at(0, 0), Some(2.0));
    // The invalid centre (1, 1): {1, 2, 3, 5, 7, 9, 10, 11} -> upper middle 7.
    assert_eq!(out.at(1, 1), Some(7.0));
    // (2, 3): {7, 8, 11, 12} -> 11.
    assert_eq!(out.at(2, 3), Some(11.0));
    // window = 1 is the identity, the hole stays a hole.
    let one = Params::new().with("window", ParamValue::Int(1));
    let sent = run_once::<Median>(&one, &[("in", image())]).unwrap();
    let out = DepthImage::view(&sent[0].1).unwrap();
    assert_eq!(
        (out.at(0, 0), out.at(1, 1), out.at(2, 3)),
        (Some(1.0), None, Some(12.0))
    );
}

#[test]
fn an_even_window_is_refused_with_the_value() {
    let even = Params::new().with("window", ParamValue::Int(4));
    let e = run_once::<Median>(&even, &[("in", image())]).err().unwrap();
    assert_eq!(e.to_string(), "param `window` = 4 must be odd");
}
