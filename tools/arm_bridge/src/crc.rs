//! The CRC32 the H1-2 checks on `LowCmd_` and sets on `LowState_`, as Unitree's SDK computes
//! it: over the message's C memory image ([`crate::idl::Layout::C`]) read as little-endian
//! 32-bit words, the last word (the crc field itself) left out.

/// The SDK's CRC32 over `words`: polynomial 0x04C11DB7, initial value 0xFFFFFFFF, each word's
/// bits taken most significant first, no reflection and no final xor.
pub fn crc32_words(words: impl IntoIterator<Item = u32>) -> u32 {
    const POLYNOMIAL: u32 = 0x04C1_1DB7;
    let mut crc = 0xFFFF_FFFFu32;
    for word in words {
        for bit in (0..32).rev() {
            let feedback = (crc >> 31) ^ ((word >> bit) & 1);
            crc <<= 1;
            if feedback == 1 {
                crc ^= POLYNOMIAL;
            }
        }
    }
    crc
}

/// CRC of a C image whose last 4 bytes are the crc field: the little-endian words before it.
pub fn crc_of_c_image(image: &[u8]) -> u32 {
    let covered = &image[..image.len().saturating_sub(4)];
    crc32_words(
        covered
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]])),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crc_is_crc32_mpeg2_over_each_words_big_endian_bytes() {
        // The SDK's word CRC is CRC-32/MPEG-2 (same polynomial and initial value, MSB first)
        // over each word's bytes, most significant first. The bytewise MPEG-2 below is checked
        // against its catalogued check value 0x0376E6E7 for the ASCII bytes "123456789".
        fn mpeg2(bytes: &[u8]) -> u32 {
            let mut crc = 0xFFFF_FFFFu32;
            for &byte in bytes {
                crc ^= u32::from(byte) << 24;
                for _ in 0..8 {
                    crc = if crc & 0x8000_0000 != 0 {
                        (crc << 1) ^ 0x04C1_1DB7
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        assert_eq!(mpeg2(b"123456789"), 0x0376_E6E7, "the reference itself");
        let words = [u32::from_be_bytes(*b"1234"), u32::from_be_bytes(*b"5678")];
        assert_eq!(crc32_words(words), mpeg2(b"12345678"));
        assert_eq!(crc32_words([]), 0xFFFF_FFFF);
    }
}
