//! The fiducial target: an AprilTag of the tag36h11 family (Olson 2011; Wang & Olson 2016) as
//! it is printed, in its own frame.
//!
//! The tag's frame has its origin at the tag's centre, x to the right and y down as the tag is
//! printed and read, z = x cross y into the tag (for a tag lying face up on a table, down). Its
//! `size_m` is the edge of the black square (8 of its 10 cells; the outer ring of cells is
//! white, the quiet zone every detector needs). Bit `i` of the family's code for `id`, most
//! significant first, is the cell at column `bit_x[i] + 1`, row `bit_y[i] + 1` of the 10 x 10
//! grid, white when set: the layout of the AprilTag library's `apriltag_to_image`, with the
//! family's tables in [`tag36h11`] (checked against the detector's own copy, so the
//! target drawn and the code decoded are one table).

pub mod tag36h11;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::VisionError;
use tag36h11::{BIT_X, BIT_Y, CODES, NBITS};

/// Cells across the whole tag, quiet zone included.
pub const GRID_CELLS: usize = 10;
/// Cells across the black square.
pub const BORDER_CELLS: usize = 8;

/// One AprilTag tag36h11 target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AprilTag {
    /// The tag's id in the family (0 to 586).
    pub id: u16,
    /// Edge of the black square (m).
    pub size_m: f64,
    /// The 10 x 10 cells, row by row: `true` white.
    cells: Vec<bool>,
}

/// What a point of the tag's plane looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// A black cell.
    Black,
    /// A white cell (the data's and the quiet zone's).
    White,
    /// Outside the tag: the table or whatever it lies on.
    Outside,
}

impl AprilTag {
    /// Tag `id` of tag36h11 with a black square of `size_m`.
    pub fn tag36h11(id: u16, size_m: f64) -> Result<Self, VisionError> {
        let Some(&code) = CODES.get(id as usize) else {
            return Err(VisionError::Invalid {
                field: "id",
                value: id as f64,
                expected: "a tag36h11 id, 0 to 586",
            });
        };
        if !(size_m.is_finite() && (0.005..=2.0).contains(&size_m)) {
            return Err(VisionError::Invalid {
                field: "size_m",
                value: size_m,
                expected: "5 mm to 2 m",
            });
        }
        let mut cells = vec![false; GRID_CELLS * GRID_CELLS];
        let border_start = (GRID_CELLS - BORDER_CELLS) / 2;
        for k in 0..GRID_CELLS {
            // The quiet zone: the outer ring is white.
            for (r, c) in [(0, k), (GRID_CELLS - 1, k), (k, 0), (k, GRID_CELLS - 1)] {
                cells[r * GRID_CELLS + c] = true;
            }
        }
        for i in 0..NBITS {
            if code & (1u64 << (NBITS - 1 - i)) != 0 {
                let c = BIT_X[i] as usize + border_start;
                let r = BIT_Y[i] as usize + border_start;
                cells[r * GRID_CELLS + c] = true;
            }
        }
        Ok(Self { id, size_m, cells })
    }

    /// The side of one cell (m).
    pub fn cell_m(&self) -> f64 {
        self.size_m / BORDER_CELLS as f64
    }

    /// What the tag's plane looks like at `(x, y)` (m, the tag's frame).
    pub fn surface_at(&self, x: f64, y: f64) -> Surface {
        let cell = self.cell_m();
        let half = GRID_CELLS as f64 / 2.0;
        self.surface_at_cell(x / cell + half, y / cell + half)
    }

    /// What the tag looks like at `(col, row)`, in cells from the grid's top-left corner
    /// (the quiet zone's outer corner; the grid spans 0 to 10 both ways).
    #[inline]
    pub fn surface_at_cell(&self, col: f64, row: f64) -> Surface {
        if !(col >= 0.0 && row >= 0.0 && col < GRID_CELLS as f64 && row < GRID_CELLS as f64) {
            return Surface::Outside;
        }
        if self.cells[row as usize * GRID_CELLS + col as usize] {
            Surface::White
        } else {
            Surface::Black
        }
    }

    /// Where the black square's corners project through `camera` (px), in
    /// [`AprilTag::corners_m`]'s order, with the tag at `camera_from_tag`; `None` when one is
    /// behind the camera.
    pub fn corner_pixels(
        &self,
        camera: &crate::camera::PinholeCamera,
        camera_from_tag: &puma_model::Pose,
    ) -> Option<[Vector2<f64>; 4]> {
        let mut out = [Vector2::zeros(); 4];
        for (k, c) in self.corners_m().iter().enumerate() {
            let p = camera_from_tag * nalgebra::Point3::new(c.x, c.y, 0.0);
            out[k] = camera.project(&p)?;
        }
        Some(out)
    }

    /// The black square's corners in the tag's frame (m), in the order detections report
    /// them: bottom-left, bottom-right, top-right, top-left as printed (`(-s, s)`, `(s, s)`,
    /// `(s, -s)`, `(-s, -s)` with `s` half the size).
    pub fn corners_m(&self) -> [Vector2<f64>; 4] {
        let s = self.size_m / 2.0;
        [
            Vector2::new(-s, s),
            Vector2::new(s, s),
            Vector2::new(s, -s),
            Vector2::new(-s, -s),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_border_is_black_the_quiet_zone_white_and_ids_differ() {
        let tag = AprilTag::tag36h11(0, 0.08).unwrap();
        let c = tag.cell_m();
        // Centre of the black border's cells, every side.
        for k in 1..9 {
            let along = -4.5 * c + k as f64 * c;
            for (x, y) in [
                (along, -3.5 * c),
                (along, 3.5 * c),
                (-3.5 * c, along),
                (3.5 * c, along),
            ] {
                assert_eq!(tag.surface_at(x, y), Surface::Black, "({x}, {y})");
            }
            for (x, y) in [(along, -4.5 * c), (-4.5 * c, along)] {
                assert_eq!(tag.surface_at(x, y), Surface::White, "({x}, {y})");
            }
        }
        assert_eq!(tag.surface_at(0.0, 6.0 * c), Surface::Outside);
        let other = AprilTag::tag36h11(1, 0.08).unwrap();
        assert_ne!(tag.cells, other.cells);
        // 36 data bits: the 6 x 6 interior holds exactly the code's set bits.
        let white_inside = (2..8)
            .flat_map(|r| (2..8).map(move |c| (r, c)))
            .filter(|(r, c)| tag.cells[r * GRID_CELLS + c])
            .count();
        assert_eq!(white_inside, CODES[0].count_ones() as usize);
        assert!(AprilTag::tag36h11(600, 0.08).is_err());
        assert!(AprilTag::tag36h11(3, 0.0).is_err());
    }

    /// The tables drawn from are the detector's, code for code and bit for bit.
    #[cfg(feature = "detector")]
    #[test]
    fn the_family_tables_are_the_detectors() {
        let family = kornia_apriltag::family::TagFamily::tag36_h11().unwrap();
        assert_eq!(family.nbits, NBITS);
        assert_eq!(family.code_data.len(), CODES.len());
        for (id, (&theirs, &ours)) in family.code_data.iter().zip(CODES.iter()).enumerate() {
            assert_eq!(theirs as u64, ours, "code {id}");
        }
        for i in 0..NBITS {
            assert_eq!(family.bit_x[i] as u8, BIT_X[i], "bit {i} column");
            assert_eq!(family.bit_y[i] as u8, BIT_Y[i], "bit {i} row");
        }
    }
}
