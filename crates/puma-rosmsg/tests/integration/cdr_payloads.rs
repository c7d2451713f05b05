//! CDR payloads against the `cdr-encoding` crate (an independent serde CDR implementation),
//! byte for byte, and a hand-counted layout; malformed payloads refused with the reason.

use byteorder::LittleEndian;
use proptest::prelude::*;
use puma_rosmsg::cdr::{decode, encode, CDR_LE_HEADER};
use puma_rosmsg::{
    Duration, Header, JointState, JointTrajectory, JointTrajectoryPoint, Quaternion, TfMessage,
    Time, Transform, TransformStamped, Vector3,
};

fn joint_state(q: [f64; 6]) -> JointState {
    JointState {
        header: Header {
            stamp: Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789,
            },
            frame_id: String::new(),
        },
        name: (1..=6).map(|i| format!("joint{i}")).collect(),
        position: q.to_vec(),
        velocity: q.iter().map(|v| v * 0.5).collect(),
        effort: q.iter().map(|v| v * 10.0).collect(),
    }
}

fn theirs<T: serde::Serialize>(message: &T) -> Vec<u8> {
    let mut bytes = CDR_LE_HEADER.to_vec();
    bytes.extend(cdr_encoding::to_vec::<_, LittleEndian>(message).unwrap());
    bytes
}

#[test]
fn a_joint_state_is_laid_out_as_cdr_says() {
    let bytes = encode(&joint_state([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])).unwrap();
    assert_eq!(&bytes[..4], &CDR_LE_HEADER);
    let body = &bytes[4..];
    assert_eq!(&body[0..4], &1_700_000_000i32.to_le_bytes());
    assert_eq!(&body[4..8], &123_456_789u32.to_le_bytes());
    // frame_id "": length 1 (the terminating NUL), then the NUL.
    assert_eq!(&body[8..13], &[1, 0, 0, 0, 0]);
    // Padding to 4, then 6 names of "jointN\0" (length 7), each padded to 4.
    assert_eq!(&body[16..20], &6u32.to_le_bytes());
    assert_eq!(&body[20..24], &7u32.to_le_bytes());
    assert_eq!(&body[24..31], b"joint1\0");
    // The last name's bytes end at 20 + 5*12 + 11 = 91: the positions' count at 92 (aligned
    // to 4), the first double at 96 (aligned to 8 from the start of the body, not the header).
    assert_eq!(&body[92..96], &6u32.to_le_bytes());
    assert_eq!(&body[96..104], &0.1f64.to_le_bytes());
}

#[test]
fn every_message_matches_the_cdr_encoding_crate_byte_for_byte() {
    let js = joint_state([1.0, -2.0, 3.5, 0.0, 1e-9, -7.25]);
    assert_eq!(encode(&js).unwrap(), theirs(&js));
    let tf = TfMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time { sec: 5, nanosec: 7 },
                frame_id: "base_link".into(),
            },
            child_frame_id: "flange".into(),
            transform: Transform {
                translation: Vector3 {
                    x: 0.1,
                    y: -0.2,
                    z: 0.3,
                },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.6,
                    z: 0.0,
                    w: 0.8,
                },
            },
        }],
    };
    assert_eq!(encode(&tf).unwrap(), theirs(&tf));
    let trajectory = JointTrajectory {
        header: Header::default(),
        joint_names: vec!["joint1".into(), "joint2".into()],
        points: vec![JointTrajectoryPoint {
            positions: vec![0.1, 0.2],
            velocities: vec![],
            accelerations: vec![],
            effort: vec![],
            time_from_start: Duration {
                sec: 2,
                nanosec: 500_000_000,
            },
        }],
    };
    assert_eq!(encode(&trajectory).unwrap(), theirs(&trajectory));
    let back: JointTrajectory = decode(&theirs(&trajectory)).unwrap();
    assert_eq!(back, trajectory);
}

#[test]
fn malformed_payloads_are_refused_with_the_reason() {
    let good = encode(&joint_state([0.0; 6])).unwrap();
    let short = decode::<JointState>(&good[..3]).unwrap_err().to_string();
    assert!(
        short.contains("shorter than the 4-byte encapsulation header"),
        "{short}"
    );
    let mut xcdr2 = good.clone();
    xcdr2[1] = 0x07;
    let e = decode::<JointState>(&xcdr2).unwrap_err().to_string();
    assert!(
        e.contains("encapsulation") && e.contains("sensor_msgs/msg/JointState"),
        "{e}"
    );
    let truncated = decode::<JointState>(&good[..good.len() - 8])
        .unwrap_err()
        .to_string();
    assert!(
        truncated.starts_with("decoding a sensor_msgs/msg/JointState"),
        "{truncated}"
    );
    let mut long = good.clone();
    long.extend_from_slice(&[0; 8]);
    let e = decode::<JointState>(&long).unwrap_err().to_string();
    assert!(e.contains("8 bytes left"), "{e}");
}

#[test]
fn durations_convert_to_the_nanosecond() {
    assert_eq!(
        Duration::from_seconds(2.5),
        Duration {
            sec: 2,
            nanosec: 500_000_000
        }
    );
    assert_eq!(
        Duration::from_seconds(-0.25),
        Duration {
            sec: -1,
            nanosec: 750_000_000
        }
    );
    assert!(
        (Duration {
            sec: -1,
            nanosec: 750_000_000
        }
        .seconds()
            + 0.25)
            .abs()
            < 1e-12
    );
    assert_eq!(
        Time::from_unix_ns(1_700_000_000_123_456_789).nanosec,
        123_456_789
    );
}

proptest! {
    #[test]
    fn joint_states_round_trip_and_match_the_other_encoder(
        q in prop::array::uniform6(-10.0f64..10.0),
        sec in 0i32..i32::MAX,
        nanosec in 0u32..1_000_000_000,
        frame in "[a-z_]{0,12}",
    ) {
        let mut js = joint_state(q);
        js.header = Header { stamp: Time { sec, nanosec }, frame_id: frame };
        let bytes = encode(&js).unwrap();
        prop_assert_eq!(&bytes, &theirs(&js));
        prop_assert_eq!(decode::<JointState>(&bytes).unwrap(), js);
    }
}
