//! What both formats write alike: numbers in their shortest exact form, poses as `xyz`/`rpy`
//! (URDF) or `pos`/`quat` (MJCF), and the XML writer.

use nalgebra::{UnitQuaternion, Vector3};
use puma_model::Pose;
use quick_xml::Writer;

/// An XML writer into memory, indented by two spaces.
pub(crate) type XmlWriter = Writer<Vec<u8>>;

/// A new writer.
pub(crate) fn writer() -> XmlWriter {
    Writer::new_with_indent(Vec::new(), b' ', 2)
}

/// The shortest decimal that reads back as exactly `x` (Rust's `Display` for `f64`); `-0` is
/// written `0`.
pub(crate) fn num(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

/// Numbers separated by spaces.
pub(crate) fn nums(values: &[f64]) -> String {
    values.iter().map(|&v| num(v)).collect::<Vec<_>>().join(" ")
}

/// A vector as `x y z`.
pub(crate) fn vec3(v: &Vector3<f64>) -> String {
    nums(&[v.x, v.y, v.z])
}

/// A rotation's roll, pitch and yaw as URDF reads them: `R = Rz(yaw) Ry(pitch) Rx(roll)`
/// (fixed axes x, y, z).
pub(crate) fn rpy(pose: &Pose) -> String {
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    nums(&[roll, pitch, yaw])
}

/// A rotation as MuJoCo's `quat` (w x y z).
pub(crate) fn quat(pose: &Pose) -> String {
    let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
    nums(&[q.w, q.i, q.j, q.k])
}

/// Writes `text` as an XML comment (`--` may not stand in one: it becomes `-`).
pub(crate) fn comment(w: &mut XmlWriter, text: &str) -> std::io::Result<()> {
    w.write_event(quick_xml::events::Event::Comment(
        quick_xml::events::BytesText::from_escaped(text.replace("--", "-")),
    ))?;
    Ok(())
}

/// The finished document as text.
pub(crate) fn finish(writer: XmlWriter) -> String {
    let mut text = String::from_utf8(writer.into_inner()).expect("the writer writes UTF-8");
    text.push('\n');
    text
}
