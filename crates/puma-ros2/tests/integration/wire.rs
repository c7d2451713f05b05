use puma_ros2::graph::{attachment, check_topic, TopicQos};

#[test]
fn the_qos_strings_are_rmw_zenohs() {
    // rmw_zenoh_cpp's `qos_to_keyexpr`: defaults (reliable, volatile, keep last 42, infinite
    // durations, automatic liveliness) left empty.
    assert_eq!(TopicQos::Stream { depth: 10 }.token(), "::,10:,:,:,,");
    assert_eq!(TopicQos::Stream { depth: 42 }.token(), "::,:,:,:,,");
    assert_eq!(TopicQos::Latched.token(), ":1:,1:,:,:,,");
}

#[test]
fn the_attachment_is_sequence_timestamp_and_gid_in_33_bytes() {
    let gid: [u8; 16] = std::array::from_fn(|i| i as u8 + 100);
    let bytes = attachment(7, -3, &gid);
    assert_eq!(bytes.len(), 33);
    assert_eq!(&bytes[0..8], &7i64.to_le_bytes());
    assert_eq!(&bytes[8..16], &(-3i64).to_le_bytes());
    assert_eq!(bytes[16], 16);
    assert_eq!(&bytes[17..], &gid);
}

#[test]
fn topic_names_are_checked_as_rcl_does() {
    for good in ["/joint_states", "/a/b_c/d2"] {
        assert!(check_topic(good).is_ok(), "{good}");
    }
    for bad in ["joint_states", "/", "/a//b", "/2a", "/a-b", "/a/"] {
        assert!(check_topic(bad).is_err(), "{bad}");
    }
}
