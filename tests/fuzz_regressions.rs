//! Every crash the fuzz targets (`fuzz/`) found, replayed through the same code in the
//! normal suite, so that a fix cannot regress without the fuzzer. The inputs are the
//! fuzzer's own artifacts, in `tests/data/fuzz/<target>-<what>`, in the target's input format.
//!
//! An out-of-memory finding is checked with this binary's own allocator, which records the
//! largest single allocation: the fix must keep it small, not merely survive on a machine
//! with memory to spare.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use edge_servo::bag::{info, repair, BagReader};

struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Largest = Largest;

fn artifact(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A `bag_files` input as the target lays it out: a flag byte (bit 0: a metadata.yaml of
/// u16 LE length follows), then the storage file. Written as a bag directory in `dir`.
fn bag_files_input(input: &[u8], dir: &Path) -> PathBuf {
    let (flags, mut rest) = input.split_first().expect("a flag byte");
    std::fs::create_dir_all(dir).unwrap();
    if flags & 1 == 1 {
        let len = usize::from(u16::from_le_bytes([rest[0], rest[1]])).min(rest.len() - 2);
        std::fs::write(dir.join("metadata.yaml"), &rest[2..2 + len]).unwrap();
        rest = &rest[2 + len..];
    }
    let storage = dir.join("bag_0.mcap");
    std::fs::write(&storage, rest).unwrap();
    storage
}

/// Found by bag_files: a Chunk whose compression string claims 2.8 GB. mcap (binrw) reserved
/// the stated length before reading, and the reader, `info` and `repair` aborted the process
/// out of memory (2 GiB under the fuzzer); now the record's lengths are checked first and the
/// chunk is reported as damage.
#[test]
fn a_chunk_claiming_a_huge_string_is_damage_not_an_allocation() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    let storage = bag_files_input(&artifact("bag_files-chunk-compression-2.8GB"), &dir);
    LARGEST.store(0, Ordering::Relaxed);
    let opened = BagReader::open(&dir).map(|r| (r.messages().count(), r.damage().to_vec()));
    let _ = BagReader::open(&storage);
    let _ = info(&dir);
    let repaired = repair(&dir);
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(
        largest < 64 << 20,
        "largest allocation {largest} bytes (opened: {opened:?}, repaired: {repaired:?})"
    );
    match opened {
        Ok((_, damage)) => assert!(
            damage
                .iter()
                .any(|d| d.what.contains("bytes left in the record")),
            "{damage:?}"
        ),
        Err(e) => assert!(e.to_string().contains("bytes left"), "{e}"),
    }
}

/// Found by bag_files: a damaged bag whose Channel's schema name holds a DEL (0x7f), as in
/// `sens\x7fr_msgs/msg/JointState`. `repair` wrote it raw into metadata.yaml (JSON's escapes
/// leave DEL and the C1 controls alone), YAML forbids it, and the repaired bag no longer
/// opened ("control characters are not allowed"). Now metadata.yaml escapes it.
#[test]
fn a_repaired_bag_with_control_characters_in_its_names_opens() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    bag_files_input(&artifact("bag_files-repair-writes-del"), &dir);
    let report = repair(&dir).expect("the bag is repaired");
    let reader = BagReader::open(&dir).unwrap_or_else(|e| panic!("{e} ({report:?})"));
    assert!(reader.is_complete(), "{:?}", reader.damage());
    let types: Vec<_> = reader
        .topics()
        .iter()
        .map(|t| t.type_name.clone())
        .collect();
    assert!(types.iter().any(|t| t.contains('\u{7f}')), "{types:?}");
    assert_eq!(reader.messages().filter(Result::is_ok).count(), 7);
    info(&dir).expect("info of the repaired bag");
}

/// A SetParameters request (`parameter_services`: the first byte chose joint_feedforward's
/// SetParameters, the rest is the request's CDR) that sets `gains.joint_a1` to an integer
/// array: the node's decision (`parameters::try_set`) took it, rounded into the double gains,
/// while the value stored said otherwise. A parameter keeps its type: refused, naming both.
#[test]
fn integer_gains_for_the_double_gains_are_refused_naming_the_types() {
    use edge_servo::config::JointFeedforwardConfig;
    use edge_servo::ros::{cdr, parameters};
    use ros2_client::rcl_interfaces::SetParametersRequest;
    use ros2_client::ParameterValue;

    let input = artifact("parameter_services-integer-gains");
    let (&choice, body) = input.split_first().unwrap();
    assert_eq!(
        (choice % 5, choice / 5 % 5),
        (0, 2),
        "SetParameters of joint_feedforward"
    );
    let request: SetParametersRequest = cdr::decode(body).unwrap();
    let share = edge_servo::cell::source_share_dir();
    let config: JointFeedforwardConfig =
        edge_servo::config::load(&share, "joint_feedforward", &[], &[]).unwrap();
    let tree = parameters::tree(&config).unwrap();
    let mut refused = Vec::new();
    for p in request.parameter {
        let value = ParameterValue::from(p.value);
        match parameters::try_set::<JointFeedforwardConfig>(&tree, &p.name, &value, &share) {
            Ok(Some(_)) => panic!("{} = {value:?} was taken", p.name),
            Ok(None) => {}
            Err(why) => refused.push(why),
        }
    }
    assert!(
        refused.iter().any(|why| why
            .starts_with("parameter 'gains.joint_a1' is of type double array, not integer array")),
        "{refused:?}"
    );
}

/// A robot description (`urdf`: the text is the `robot_description` parameter) with a name of
/// an empty prefix under a default namespace, `<t xmlns="-" :=""/>` (the fuzzer's minimised
/// input): urdf-rs's XML printer panicked on it ("No namespace prefix bound"), so a node given
/// it as its robot_description would have died. It is now that description's error, naming it.
#[test]
fn a_robot_description_urdf_rs_panics_on_is_an_error_naming_it() {
    use edge_servo::cell::CellConfig;
    let text = String::from_utf8(artifact("urdf-empty-prefix-under-default-namespace")).unwrap();
    let share = edge_servo::cell::source_share_dir();
    let mut params = CellConfig::from_share_dir(&share).unwrap().params;
    params.robot_description = text;
    let e = CellConfig::from_params(&params, &share)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("robot_description") && e.contains("No namespace prefix bound"),
        "{e}"
    );
}
