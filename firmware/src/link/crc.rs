//! CRC-32 (IEEE 802.3, reflected, as zlib computes it).
//!
//! A byte at a time from a 1 KB table, except on the AVR: there a table
//! lives in RAM (flash needs other instructions to read), so the Mega
//! takes the same CRC half a byte at a time from a 64-byte table.

const fn make_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

#[cfg(not(target_arch = "avr"))]
static TABLE: [u32; 256] = make_table();

/// The CRC of one half byte, `NIBBLES[i]` for the low four bits `i`.
const fn make_nibbles() -> [u32; 16] {
    let bytes = make_table();
    let mut table = [0u32; 16];
    let mut i = 0;
    while i < 16 {
        // The byte table's entry for `i << 4` is the CRC of `i` shifted
        // four more times: four of its steps.
        table[i] = bytes[i * 16];
        i += 1;
    }
    table
}

static NIBBLES: [u32; 16] = make_nibbles();

/// The CRC-32 of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    #[cfg(not(target_arch = "avr"))]
    {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c = TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
        }
        c ^ 0xFFFF_FFFF
    }
    #[cfg(target_arch = "avr")]
    {
        crc32_by_nibbles(data)
    }
}

/// The same CRC-32 half a byte at a time (the AVR's [`crc32`]).
pub fn crc32_by_nibbles(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c ^= u32::from(b);
        c = NIBBLES[(c & 0xF) as usize] ^ (c >> 4);
        c = NIBBLES[(c & 0xF) as usize] ^ (c >> 4);
    }
    c ^ 0xFFFF_FFFF
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32_by_nibbles(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32_by_nibbles(b""), 0);
    }

    #[test]
    fn half_bytes_give_the_same_crc_as_bytes() {
        let mut data = [0u8; 300];
        let mut x = 0x1234_5678u32;
        for i in 0..data.len() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            data[i] = (x >> 16) as u8;
            assert_eq!(crc32(&data[..=i]), crc32_by_nibbles(&data[..=i]));
        }
    }
}
