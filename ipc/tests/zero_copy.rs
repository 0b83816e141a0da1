//! The consumer's message bytes are the very shared memory the producer's
//! plugin wrote into: no copy on send or receive.

use radarflow_core::message::{DType, MessageHeader, PortSchema, Shape, TensorSchema};
use radarflow_core::plugin::OutputBackend;
use radarflow_ipc::io::{InputBridge, ShmOutPort, ShmOutputs};
use radarflow_ipc::transport::{EdgeService, ServiceSpec, open_node};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The mapping of `/proc/self/maps` that holds `addr`: (file, offset of
/// `addr` in that file).
fn mapping_of(addr: usize) -> Option<(String, usize)> {
    let maps = std::fs::read_to_string("/proc/self/maps").ok()?;
    for line in maps.lines() {
        let mut parts = line.split_whitespace();
        let range = parts.next()?;
        let _perms = parts.next()?;
        let offset = usize::from_str_radix(parts.next()?, 16).ok()?;
        let _dev = parts.next()?;
        let _inode = parts.next()?;
        let path = parts.next().unwrap_or("").to_string();
        let (lo, hi) = range.split_once('-')?;
        let (lo, hi) = (
            usize::from_str_radix(lo, 16).ok()?,
            usize::from_str_radix(hi, 16).ok()?,
        );
        if (lo..hi).contains(&addr) {
            return Some((path, addr - lo + offset));
        }
    }
    None
}

#[test]
fn the_consumer_reads_the_bytes_the_producer_wrote_in_shared_memory() {
    let node = open_node("rf-zero-copy-test").unwrap();
    let schema = PortSchema::tensors(vec![TensorSchema::new(
        "data",
        DType::F32,
        Shape::fixed(&[1024, 256]),
    )]);
    let bytes = 1024 * 256 * 4;
    let spec = ServiceSpec {
        name: format!("radarflow/test-{}/src/out", std::process::id()),
        slot_bytes: bytes,
        readers: 1,
        depth: 2,
        in_flight: 3,
        loans: 2,
        safe_overflow: false,
    };
    let service = Arc::new(EdgeService::open(&node, &spec).unwrap());
    let port = ShmOutPort::new("out", schema.clone(), Some(service.clone()), true, false).unwrap();
    let mut outputs = ShmOutputs { ports: vec![port] };
    let done = Arc::new(AtomicBool::new(false));
    let (mut bridge, rx) =
        InputBridge::start(service.clone(), schema, 2, false, done.clone(), "t".into()).unwrap();
    assert!(service.wait_for_readers(1, Duration::from_secs(5)));

    let header = MessageHeader {
        sequence: 7,
        stamp_ns: 42,
        ..Default::default()
    };
    let mut out = outputs.lend(0, None, header).unwrap();
    let written = {
        let mut t = out.tensor_mut::<f32>("data").unwrap();
        for (i, x) in t.data_mut().iter_mut().enumerate() {
            *x = i as f32 * 0.5;
        }
        t.data_mut().as_ptr() as usize
    };
    // The runtime stamps origins on the monotonic clock; any value will do
    // to see that it crosses.
    out.set_origin_ns(123_456_789);
    outputs.send(0, out).unwrap();

    let msg = rx.recv_timeout(Duration::from_secs(5)).expect("a message");
    assert_eq!(msg.header().sequence, 7);
    assert_eq!(msg.header().stamp_ns, 42);
    assert_eq!(msg.origin_ns(), Some(123_456_789), "the origin crosses");
    let t = msg.tensor::<f32>("data").unwrap();
    assert_eq!(t.shape(), &[1024, 256]);
    assert_eq!(t.data()[1000], 500.0);
    let read = t.data().as_ptr() as usize;

    let (wfile, woff) = mapping_of(written).expect("the lent buffer is mapped");
    let (rfile, roff) = mapping_of(read).expect("the received bytes are mapped");
    assert!(
        wfile.starts_with("/dev/shm/iox2_"),
        "the producer wrote into {wfile}, not iceoryx2 shared memory"
    );
    assert_eq!(
        (rfile.as_str(), roff),
        (wfile.as_str(), woff),
        "the consumer reads the same bytes of the same segment"
    );

    // A relay across processes (one copy into a fresh sample) keeps the
    // message's origin too.
    outputs.forward(0, &msg).unwrap();
    let relayed = rx.recv_timeout(Duration::from_secs(5)).expect("a relay");
    assert_eq!(relayed.origin_ns(), Some(123_456_789));
    assert!(!relayed.same_buffer(&msg));

    drop(relayed);
    drop(msg);
    drop(outputs);
    done.store(true, Ordering::Release);
    bridge.join();
    drop(bridge);
    drop(service);
    drop(node);
    radarflow_ipc::transport::remove_global_segment_if_unused();
}
