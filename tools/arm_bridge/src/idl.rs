//! The unitree_hg DDS types the H1-2 speaks (`unitree_hg::msg::dds_::LowCmd_` and
//! `LowState_`), their XCDR1 encoding, their C memory image and the CRC32 the robot checks.
//!
//! Two byte layouts of the same fields matter:
//! - on the wire, plain CDR (XCDR1, little-endian): every primitive aligned to its own size,
//!   counted from the start of the body, structs themselves unaligned;
//! - for the CRC, the struct as the C++ SDK holds it in memory: the same, plus each nested
//!   struct aligned to (and padded out to) its largest member, so `LowCmd_` is 1004 bytes, not
//!   the 1000 it takes on the wire.
//!
//! Both are written by one walk over the fields ([`Image`]); only the struct rule differs.

/// Motor slots in every unitree_hg message (the H1-2 uses 0..=26; slot 27 carries the arm_sdk
/// weight).
pub const MOTOR_SLOTS: usize = 35;

/// DDS type name of [`LowCmd`].
pub const LOW_CMD_TYPE: &str = "unitree_hg::msg::dds_::LowCmd_";
/// DDS type name of [`LowState`].
pub const LOW_STATE_TYPE: &str = "unitree_hg::msg::dds_::LowState_";

/// One motor's command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorCmd {
    /// 1 = enabled (servo), 0 = disabled.
    pub mode: u8,
    /// Target position, rad.
    pub q: f32,
    /// Target velocity, rad/s.
    pub dq: f32,
    /// Feed-forward torque, N·m.
    pub tau: f32,
    /// Position gain, N·m/rad.
    pub kp: f32,
    /// Velocity gain, N·m·s/rad.
    pub kd: f32,
    /// Unused by the robot.
    pub reserve: u32,
}

/// `unitree_hg::msg::dds_::LowCmd_`, on `rt/lowcmd` and `rt/arm_sdk`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowCmd {
    /// Ankle mode (0 = pitch/roll).
    pub mode_pr: u8,
    /// Echo of `LowState_::mode_machine`.
    pub mode_machine: u8,
    /// The 35 motor slots.
    pub motor_cmd: [MotorCmd; MOTOR_SLOTS],
    /// Unused.
    pub reserve: [u32; 4],
    /// [`crate::crc::crc32_words`] of the C image without this field.
    pub crc: u32,
}

/// The IMU part of [`LowState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuState {
    /// w, x, y, z.
    pub quaternion: [f32; 4],
    /// rad/s.
    pub gyroscope: [f32; 3],
    /// m/s².
    pub accelerometer: [f32; 3],
    /// rad.
    pub rpy: [f32; 3],
    /// °C.
    pub temperature: i16,
}

/// One motor's measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorState {
    /// Motor mode.
    pub mode: u8,
    /// Position, rad.
    pub q: f32,
    /// Velocity, rad/s.
    pub dq: f32,
    /// Acceleration, rad/s².
    pub ddq: f32,
    /// Estimated torque, N·m.
    pub tau_est: f32,
    /// Winding and case temperature, °C.
    pub temperature: [i16; 2],
    /// Supply voltage, V.
    pub vol: f32,
    /// Sensor words.
    pub sensor: [u32; 2],
    /// Motor status bits.
    pub motor_state: u32,
    /// Unused.
    pub reserve: [u32; 4],
}

/// `unitree_hg::msg::dds_::LowState_`, on `rt/lowstate`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowState {
    /// Firmware version.
    pub version: [u32; 2],
    /// Ankle mode.
    pub mode_pr: u8,
    /// Robot type, echoed in every command.
    pub mode_machine: u8,
    /// Robot tick, ms.
    pub tick: u32,
    /// IMU.
    pub imu_state: ImuState,
    /// The 35 motor slots.
    pub motor_state: [MotorState; MOTOR_SLOTS],
    /// Remote control bytes.
    pub wireless_remote: [u8; 40],
    /// Unused.
    pub reserve: [u32; 4],
    /// [`crate::crc::crc32_words`] of the C image without this field.
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        LowCmd {
            mode_pr: 0,
            mode_machine: 0,
            motor_cmd: [MotorCmd::default(); MOTOR_SLOTS],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

impl Default for LowState {
    fn default() -> Self {
        LowState {
            version: [0; 2],
            mode_pr: 0,
            mode_machine: 0,
            tick: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); MOTOR_SLOTS],
            wireless_remote: [0; 40],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

/// Which byte layout an [`Image`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// XCDR1 body: primitives aligned to their size, structs unaligned.
    Cdr,
    /// C memory: as CDR, plus each struct aligned and padded to its largest member.
    C,
}

/// Little-endian bytes of a message in one [`Layout`].
#[derive(Debug, Clone)]
pub struct Image {
    layout: Layout,
    bytes: Vec<u8>,
}

impl Image {
    /// An empty image.
    pub fn new(layout: Layout) -> Self {
        Image {
            layout,
            bytes: Vec::with_capacity(2200),
        }
    }

    /// The bytes so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    fn pad_to(&mut self, align: usize) {
        while !self.bytes.len().is_multiple_of(align) {
            self.bytes.push(0);
        }
    }

    fn put(&mut self, le: &[u8]) {
        self.pad_to(le.len());
        self.bytes.extend_from_slice(le);
    }

    fn structure(&mut self, align: usize, body: impl FnOnce(&mut Self)) {
        if self.layout == Layout::C {
            self.pad_to(align);
        }
        body(self);
        if self.layout == Layout::C {
            self.pad_to(align);
        }
    }

    fn u8(&mut self, v: u8) {
        self.put(&[v]);
    }
    fn i16(&mut self, v: i16) {
        self.put(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.put(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.put(&v.to_le_bytes());
    }
}

impl MotorCmd {
    fn write(&self, out: &mut Image) {
        out.structure(4, |out| {
            out.u8(self.mode);
            for v in [self.q, self.dq, self.tau, self.kp, self.kd] {
                out.f32(v);
            }
            out.u32(self.reserve);
        });
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(MotorCmd {
            mode: r.u8()?,
            q: r.f32()?,
            dq: r.f32()?,
            tau: r.f32()?,
            kp: r.f32()?,
            kd: r.f32()?,
            reserve: r.u32()?,
        })
    }
}

impl LowCmd {
    /// Write every field, the crc last.
    pub fn write(&self, out: &mut Image) {
        out.structure(4, |out| {
            out.u8(self.mode_pr);
            out.u8(self.mode_machine);
            for motor in &self.motor_cmd {
                motor.write(out);
            }
            for v in self.reserve {
                out.u32(v);
            }
            out.u32(self.crc);
        });
    }

    /// The CRC the robot expects for this message's other fields.
    pub fn computed_crc(&self) -> u32 {
        let mut image = Image::new(Layout::C);
        self.write(&mut image);
        crate::crc::crc_of_c_image(image.bytes())
    }

    /// Decode an XCDR1 body.
    pub fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let mode_pr = r.u8()?;
        let mode_machine = r.u8()?;
        let mut motor_cmd = [MotorCmd::default(); MOTOR_SLOTS];
        for motor in &mut motor_cmd {
            *motor = MotorCmd::read(r)?;
        }
        Ok(LowCmd {
            mode_pr,
            mode_machine,
            motor_cmd,
            reserve: [r.u32()?, r.u32()?, r.u32()?, r.u32()?],
            crc: r.u32()?,
        })
    }
}

impl ImuState {
    fn write(&self, out: &mut Image) {
        out.structure(4, |out| {
            for v in self
                .quaternion
                .iter()
                .chain(&self.gyroscope)
                .chain(&self.accelerometer)
                .chain(&self.rpy)
            {
                out.f32(*v);
            }
            out.i16(self.temperature);
        });
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let mut f = [0f32; 13];
        for v in &mut f {
            *v = r.f32()?;
        }
        Ok(ImuState {
            quaternion: [f[0], f[1], f[2], f[3]],
            gyroscope: [f[4], f[5], f[6]],
            accelerometer: [f[7], f[8], f[9]],
            rpy: [f[10], f[11], f[12]],
            temperature: r.i16()?,
        })
    }
}

impl MotorState {
    fn write(&self, out: &mut Image) {
        out.structure(4, |out| {
            out.u8(self.mode);
            for v in [self.q, self.dq, self.ddq, self.tau_est] {
                out.f32(v);
            }
            out.i16(self.temperature[0]);
            out.i16(self.temperature[1]);
            out.f32(self.vol);
            for v in self.sensor {
                out.u32(v);
            }
            out.u32(self.motor_state);
            for v in self.reserve {
                out.u32(v);
            }
        });
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(MotorState {
            mode: r.u8()?,
            q: r.f32()?,
            dq: r.f32()?,
            ddq: r.f32()?,
            tau_est: r.f32()?,
            temperature: [r.i16()?, r.i16()?],
            vol: r.f32()?,
            sensor: [r.u32()?, r.u32()?],
            motor_state: r.u32()?,
            reserve: [r.u32()?, r.u32()?, r.u32()?, r.u32()?],
        })
    }
}

impl LowState {
    /// Write every field, the crc last.
    pub fn write(&self, out: &mut Image) {
        out.structure(4, |out| {
            out.u32(self.version[0]);
            out.u32(self.version[1]);
            out.u8(self.mode_pr);
            out.u8(self.mode_machine);
            out.u32(self.tick);
            self.imu_state.write(out);
            for motor in &self.motor_state {
                motor.write(out);
            }
            for v in self.wireless_remote {
                out.u8(v);
            }
            for v in self.reserve {
                out.u32(v);
            }
            out.u32(self.crc);
        });
    }

    /// The CRC the robot computes for this message's other fields.
    pub fn computed_crc(&self) -> u32 {
        let mut image = Image::new(Layout::C);
        self.write(&mut image);
        crate::crc::crc_of_c_image(image.bytes())
    }

    /// Decode an XCDR1 body.
    pub fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let version = [r.u32()?, r.u32()?];
        let mode_pr = r.u8()?;
        let mode_machine = r.u8()?;
        let tick = r.u32()?;
        let imu_state = ImuState::read(r)?;
        let mut motor_state = [MotorState::default(); MOTOR_SLOTS];
        for motor in &mut motor_state {
            *motor = MotorState::read(r)?;
        }
        let mut wireless_remote = [0u8; 40];
        for v in &mut wireless_remote {
            *v = r.u8()?;
        }
        Ok(LowState {
            version,
            mode_pr,
            mode_machine,
            tick,
            imu_state,
            motor_state,
            wireless_remote,
            reserve: [r.u32()?, r.u32()?, r.u32()?, r.u32()?],
            crc: r.u32()?,
        })
    }
}

/// A CDR body that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The body ended before the field at `offset`.
    #[error(
        "the CDR body ends at {len} bytes, before the field at offset {offset} ({size} bytes)"
    )]
    Truncated {
        /// Where the field starts.
        offset: usize,
        /// Its size.
        size: usize,
        /// The body's length.
        len: usize,
    },
    /// An encapsulation other than plain CDR.
    #[error("unsupported CDR encapsulation {0:#06x} (expected plain CDR, little- or big-endian)")]
    Encapsulation(u16),
}

/// Reads an XCDR1 body of either byte order.
#[derive(Debug)]
pub struct Reader<'a> {
    body: &'a [u8],
    offset: usize,
    little_endian: bool,
}

impl<'a> Reader<'a> {
    /// Read `body` (after the 4-byte encapsulation header) in the given byte order.
    pub fn new(body: &'a [u8], little_endian: bool) -> Self {
        Reader {
            body,
            offset: 0,
            little_endian,
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let start = self.offset.next_multiple_of(N);
        let bytes = self
            .body
            .get(start..start + N)
            .ok_or(DecodeError::Truncated {
                offset: start,
                size: N,
                len: self.body.len(),
            })?;
        self.offset = start + N;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take::<1>()?[0])
    }
    fn i16(&mut self) -> Result<i16, DecodeError> {
        Ok(i16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.take()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(layout: Layout, write: impl Fn(&mut Image)) -> Vec<u8> {
        let mut out = Image::new(layout);
        write(&mut out);
        out.bytes().to_vec()
    }

    #[test]
    fn the_c_images_have_the_sdk_sizes_and_the_wire_is_smaller() {
        // The SDK's Python packing formats give 1004 bytes (LowCmd_) and 2092 (LowState_).
        let cmd = LowCmd::default();
        assert_eq!(image(Layout::C, |o| cmd.write(o)).len(), 1004);
        assert_eq!(image(Layout::Cdr, |o| cmd.write(o)).len(), 1000);
        let state = LowState::default();
        assert_eq!(image(Layout::C, |o| state.write(o)).len(), 2092);
    }

    #[test]
    fn c_layout_pads_after_mode_pr_and_mode_machine_but_the_wire_does_not() {
        let mut cmd = LowCmd {
            mode_pr: 0xAA,
            mode_machine: 0xBB,
            ..LowCmd::default()
        };
        cmd.motor_cmd[0].mode = 0xCC;
        cmd.motor_cmd[0].q = 1.0;
        let c = image(Layout::C, |o| cmd.write(o));
        assert_eq!(&c[..8], &[0xAA, 0xBB, 0, 0, 0xCC, 0, 0, 0]);
        assert_eq!(&c[8..12], &1.0f32.to_le_bytes());
        let wire = image(Layout::Cdr, |o| cmd.write(o));
        assert_eq!(&wire[..4], &[0xAA, 0xBB, 0xCC, 0]);
        assert_eq!(&wire[4..8], &1.0f32.to_le_bytes());
    }

    #[test]
    fn low_state_round_trips_through_the_wire_in_both_byte_orders() {
        let mut state = LowState {
            version: [7, 9],
            mode_machine: 6,
            tick: 123_456,
            ..LowState::default()
        };
        state.imu_state.temperature = -3;
        for (i, m) in state.motor_state.iter_mut().enumerate() {
            m.mode = i as u8;
            m.q = i as f32 * 0.25 - 3.0;
            m.dq = -(i as f32);
            m.tau_est = i as f32 * 0.5;
            m.temperature = [i as i16, -(i as i16)];
            m.reserve = [1, 2, 3, i as u32];
        }
        state.wireless_remote[39] = 0xEE;
        state.crc = state.computed_crc();
        let wire = image(Layout::Cdr, |o| state.write(o));
        let back = LowState::read(&mut Reader::new(&wire, true)).expect("decodes");
        assert_eq!(back, state);
        assert_eq!(back.computed_crc(), state.crc);
        // Big-endian: every primitive byte-swapped in place (alignment is the same).
        let mut swapped = wire.clone();
        let mut offset = 0usize;
        let sizes = primitive_sizes_of_low_state();
        for size in sizes {
            offset = offset.next_multiple_of(size);
            swapped[offset..offset + size].reverse();
            offset += size;
        }
        assert_eq!(offset, wire.len());
        assert_eq!(
            LowState::read(&mut Reader::new(&swapped, false)).expect("decodes"),
            state
        );
        let short = &wire[..wire.len() - 2];
        assert!(matches!(
            LowState::read(&mut Reader::new(short, true)),
            Err(DecodeError::Truncated { .. })
        ));
    }

    fn primitive_sizes_of_low_state() -> Vec<usize> {
        let mut sizes = vec![4, 4, 1, 1, 4];
        sizes.extend([4; 13]);
        sizes.push(2);
        for _ in 0..MOTOR_SLOTS {
            sizes.push(1);
            sizes.extend([4; 4]);
            sizes.extend([2, 2]);
            sizes.extend([4; 8]);
        }
        sizes.extend([1; 40]);
        sizes.extend([4; 5]);
        sizes
    }

    #[test]
    fn low_cmd_crcs_match_vectors_from_the_python_peers_independent_implementation() {
        // Computed by tests/arm_peer.py (struct.pack with the SDK's C packing format, then a
        // table-driven bytewise CRC-32/MPEG-2), not by this crate.
        assert_eq!(LowCmd::default().computed_crc(), 0xfe17_2f9f);
        let mut cmd = LowCmd {
            mode_machine: 6,
            reserve: [1, 2, 3, 4],
            ..LowCmd::default()
        };
        for (i, m) in cmd.motor_cmd.iter_mut().enumerate() {
            let x = i as f64;
            *m = MotorCmd {
                mode: (i % 2) as u8,
                q: (x * 0.5) as f32,
                dq: (0.0 - x) as f32, // +0.0 for motor 0, as Python has it
                tau: (0.25 * x) as f32,
                kp: (10.0 * x) as f32,
                kd: (0.1 * x) as f32,
                reserve: i as u32,
            };
        }
        assert_eq!(cmd.computed_crc(), 0xa776_f778);
        // The crc field itself is not covered.
        cmd.crc = 0x1234_5678;
        assert_eq!(cmd.computed_crc(), 0xa776_f778);
    }
}
