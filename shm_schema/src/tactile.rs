//! The RH56DFTP tactile layout: 17 taxel pads per hand, 1062 taxels, in the order of the hand's
//! register map (little, ring, middle, index, thumb, palm), each pad row-major.

/// Which digit (or the palm) a pad sits on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Digit {
    /// Little finger.
    Little,
    /// Ring finger.
    Ring,
    /// Middle finger.
    Middle,
    /// Index finger.
    Index,
    /// Thumb.
    Thumb,
    /// Palm.
    Palm,
}

impl Digit {
    /// The actuator (index in the hand's 6-slice) that closes this digit, if any.
    /// The thumb is closed by its bend actuator; the palm has none.
    pub const fn actuator(self) -> Option<usize> {
        match self {
            Digit::Little => Some(0),
            Digit::Ring => Some(1),
            Digit::Middle => Some(2),
            Digit::Index => Some(3),
            Digit::Thumb => Some(4),
            Digit::Palm => None,
        }
    }
}

/// Where on the digit a pad is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PadPart {
    /// Fingertip, 3×3.
    Tip,
    /// Distal phalanx face ("top"), 12×8.
    Top,
    /// Thumb middle phalanx, 3×3.
    Middle,
    /// Proximal phalanx face ("pad"/"palm" side of the finger).
    Pad,
    /// The palm, 8×14.
    Palm,
}

/// One taxel pad: its grid, its place in the hand's taxel array and the URDF link it is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PadSpec {
    /// Register-map block name.
    pub name: &'static str,
    /// Digit carrying the pad.
    pub digit: Digit,
    /// Part of the digit.
    pub part: PadPart,
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// First taxel of this pad in the hand's taxel array.
    pub offset: usize,
    /// URDF link (without the `left_`/`right_` prefix) whose collision box is this pad.
    pub link: &'static str,
    /// Start address of the block in the hand's Modbus register map.
    pub register_addr: u16,
}

impl PadSpec {
    /// Number of taxels on the pad.
    pub const fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Whether the pad has no taxels (never true for the RH56DFTP).
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[allow(clippy::too_many_arguments)]
const fn pad(
    name: &'static str,
    digit: Digit,
    part: PadPart,
    rows: usize,
    cols: usize,
    offset: usize,
    link: &'static str,
    register_addr: u16,
) -> PadSpec {
    PadSpec {
        name,
        digit,
        part,
        rows,
        cols,
        offset,
        link,
        register_addr,
    }
}

/// Pads per hand.
pub const PADS_PER_HAND: usize = 17;
/// Taxels per hand.
pub const TAXELS_PER_HAND: usize = 1062;

/// The 17 pads of one hand in register-map order. Offsets are cumulative taxel counts.
pub const PADS: [PadSpec; PADS_PER_HAND] = [
    pad(
        "fingerone_tip_touch",
        Digit::Little,
        PadPart::Tip,
        3,
        3,
        0,
        "little_force_sensor_3",
        3000,
    ),
    pad(
        "fingerone_top_touch",
        Digit::Little,
        PadPart::Top,
        12,
        8,
        9,
        "little_force_sensor_2",
        3018,
    ),
    pad(
        "fingerone_palm_touch",
        Digit::Little,
        PadPart::Pad,
        10,
        8,
        105,
        "little_force_sensor_1",
        3210,
    ),
    pad(
        "fingertwo_tip_touch",
        Digit::Ring,
        PadPart::Tip,
        3,
        3,
        185,
        "ring_force_sensor_3",
        3370,
    ),
    pad(
        "fingertwo_top_touch",
        Digit::Ring,
        PadPart::Top,
        12,
        8,
        194,
        "ring_force_sensor_2",
        3388,
    ),
    pad(
        "fingertwo_palm_touch",
        Digit::Ring,
        PadPart::Pad,
        10,
        8,
        290,
        "ring_force_sensor_1",
        3580,
    ),
    pad(
        "fingerthree_tip_touch",
        Digit::Middle,
        PadPart::Tip,
        3,
        3,
        370,
        "middle_force_sensor_3",
        3740,
    ),
    pad(
        "fingerthree_top_touch",
        Digit::Middle,
        PadPart::Top,
        12,
        8,
        379,
        "middle_force_sensor_2",
        3758,
    ),
    pad(
        "fingerthree_palm_touch",
        Digit::Middle,
        PadPart::Pad,
        10,
        8,
        475,
        "middle_force_sensor_1",
        3950,
    ),
    pad(
        "fingerfour_tip_touch",
        Digit::Index,
        PadPart::Tip,
        3,
        3,
        555,
        "index_force_sensor_3",
        4110,
    ),
    pad(
        "fingerfour_top_touch",
        Digit::Index,
        PadPart::Top,
        12,
        8,
        564,
        "index_force_sensor_2",
        4128,
    ),
    pad(
        "fingerfour_palm_touch",
        Digit::Index,
        PadPart::Pad,
        10,
        8,
        660,
        "index_force_sensor_1",
        4320,
    ),
    pad(
        "fingerfive_tip_touch",
        Digit::Thumb,
        PadPart::Tip,
        3,
        3,
        740,
        "thumb_force_sensor_4",
        4480,
    ),
    pad(
        "fingerfive_top_touch",
        Digit::Thumb,
        PadPart::Top,
        12,
        8,
        749,
        "thumb_force_sensor_3",
        4498,
    ),
    pad(
        "fingerfive_middle_touch",
        Digit::Thumb,
        PadPart::Middle,
        3,
        3,
        845,
        "thumb_force_sensor_2",
        4690,
    ),
    pad(
        "fingerfive_palm_touch",
        Digit::Thumb,
        PadPart::Pad,
        12,
        8,
        854,
        "thumb_force_sensor_1",
        4708,
    ),
    pad(
        "palm_touch",
        Digit::Palm,
        PadPart::Palm,
        8,
        14,
        950,
        "palm_force_sensor",
        4900,
    ),
];

/// Largest raw taxel value (12-bit sensor, as simulation bridges assume).
pub const TAXEL_MAX_RAW: u16 = 4095;

/// Largest taxel value over all pads of `digit` in one hand's taxel array.
pub fn max_taxel_on(taxels: &[u16; TAXELS_PER_HAND], digit: Digit) -> u16 {
    let mut max = 0u16;
    for spec in PADS.iter().filter(|p| p.digit == digit) {
        for &value in &taxels[spec.offset..spec.offset + spec.len()] {
            max = max.max(value);
        }
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pads_tile_the_taxel_array_without_gaps() {
        let mut next = 0;
        for spec in PADS {
            assert_eq!(spec.offset, next, "{}", spec.name);
            next += spec.len();
        }
        assert_eq!(next, TAXELS_PER_HAND);
    }

    #[test]
    fn register_blocks_are_two_bytes_per_taxel_apart() {
        for pair in PADS.windows(2) {
            let bytes = pair[1].register_addr - pair[0].register_addr;
            assert_eq!(bytes as usize, 2 * pair[0].len(), "{}", pair[0].name);
        }
    }

    #[test]
    fn max_taxel_looks_only_at_the_digit_asked_for() {
        let mut taxels = [0u16; TAXELS_PER_HAND];
        taxels[PADS[10].offset + 5] = 700; // index top
        taxels[PADS[16].offset] = 900; // palm
        assert_eq!(max_taxel_on(&taxels, Digit::Index), 700);
        assert_eq!(max_taxel_on(&taxels, Digit::Palm), 900);
        assert_eq!(max_taxel_on(&taxels, Digit::Little), 0);
    }
}
