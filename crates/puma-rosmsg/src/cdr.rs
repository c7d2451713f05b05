//! CDR payloads as ROS 2 sends them: the 4-byte encapsulation header, then the message in
//! plain CDR (XCDR1) with alignment counted from the end of the header (rmw_zenoh's
//! `type_support.cpp`, `serialize_encapsulation`; the header's layout from the OMG's DDS-XTypes
//! 1.3, 7.6.3.1.2: two bytes of representation identifier, two of options).

use hiroz_cdr::{BigEndian, LittleEndian};

use crate::{RosMessage, RosMsgError};

/// The encapsulation header of little-endian plain CDR (`CDR_LE`), what ROS 2 sends from
/// little-endian machines.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Big-endian plain CDR (`CDR_BE`), accepted on input.
const CDR_BE_ID: [u8; 2] = [0x00, 0x00];
const CDR_LE_ID: [u8; 2] = [0x00, 0x01];

/// Encodes `message` with its encapsulation header into `out` (cleared first; its capacity is
/// kept, so a publisher that reuses one buffer allocates only while messages grow).
pub fn encode_into<M: RosMessage>(message: &M, out: &mut Vec<u8>) -> Result<(), RosMsgError> {
    out.clear();
    out.extend_from_slice(&CDR_LE_HEADER);
    // The serializer aligns from where it starts, so from the end of the header.
    let mut serializer = hiroz_cdr::CdrSerializer::<LittleEndian>::new(out);
    message
        .serialize(&mut serializer)
        .map_err(|e| RosMsgError::Encode {
            type_name: M::TYPE.name,
            what: e.to_string(),
        })
}

/// Encodes `message` with its encapsulation header.
pub fn encode<M: RosMessage>(message: &M) -> Result<Vec<u8>, RosMsgError> {
    let mut out = Vec::with_capacity(256);
    encode_into(message, &mut out)?;
    Ok(out)
}

/// Decodes a payload with its encapsulation header (little- or big-endian plain CDR); the
/// error says what is wrong and where.
pub fn decode<M: RosMessage>(payload: &[u8]) -> Result<M, RosMsgError> {
    let error = |what: String| RosMsgError::Decode {
        type_name: M::TYPE.name,
        what,
    };
    if payload.len() < 4 {
        return Err(error(format!(
            "{} bytes: shorter than the 4-byte encapsulation header",
            payload.len()
        )));
    }
    let (header, body) = payload.split_at(4);
    let (message, used) = match [header[0], header[1]] {
        CDR_LE_ID => hiroz_cdr::from_bytes::<M, LittleEndian>(body),
        CDR_BE_ID => hiroz_cdr::from_bytes::<M, BigEndian>(body),
        id => {
            return Err(error(format!(
                "encapsulation {id:02x?}: expected plain CDR (00 00 or 00 01)"
            )))
        }
    }
    .map_err(|e| error(e.to_string()))?;
    // The sender may pad the end to a multiple of 4 (the options' low bits say how much).
    if body.len() - used > 3 {
        return Err(error(format!(
            "{} bytes left after the message: not a {}",
            body.len() - used,
            M::TYPE.name
        )));
    }
    Ok(message)
}
