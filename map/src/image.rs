//! PNG encoding: the one place the workspace writes PNG images, for maps,
//! the mapper's layers and the web gateway's canvases.
//!
//! Pixels are given row by row from the image's top row down (a PNG's
//! order); a grid's row 0 is its bottom row, so callers that draw a grid
//! hand its rows over last row first (see [`encode_png`]). Every image is
//! compressed with the png crate's fast setting: the maps are redrawn
//! often on a Raspberry Pi, and the files are a few percent larger than
//! with the default.

use crate::{Cell, GridMap};

/// Encodes `pixels` (rows top-down) with `color` and, for an indexed
/// image, its RGB `palette`.
fn encode(
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    palette: Option<&[u8]>,
    pixels: &[u8],
) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(color);
    encoder.set_depth(depth);
    if let Some(p) = palette {
        encoder.set_palette(p);
    }
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(pixels)?;
    writer.finish()?;
    Ok(out)
}

/// An 8-bit grayscale PNG of `width` x `height` pixels, one byte per
/// pixel, rows top-down. Fails when `pixels` does not hold
/// `width * height` bytes or a side is zero.
pub fn encode_gray8(width: u32, height: u32, pixels: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    encode(
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
        None,
        pixels,
    )
}

/// A 16-bit grayscale PNG of `width` x `height` samples, rows top-down.
/// Fails when `samples` does not hold `width * height` values or a side
/// is zero.
pub fn encode_gray16(
    width: u32,
    height: u32,
    samples: &[u16],
) -> Result<Vec<u8>, png::EncodingError> {
    let bytes: Vec<u8> = samples.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode(
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        None,
        &bytes,
    )
}

/// An 8-bit colour PNG whose pixels are indices into `palette`, a list of
/// RGB triples (at most 256), rows top-down. Fails when `indices` does not
/// hold `width * height` bytes, a side is zero or the palette is unusable.
pub fn encode_indexed(
    width: u32,
    height: u32,
    palette: &[u8],
    indices: &[u8],
) -> Result<Vec<u8>, png::EncodingError> {
    encode(
        width,
        height,
        png::ColorType::Indexed,
        png::BitDepth::Eight,
        Some(palette),
        indices,
    )
}

/// Encodes a grid as an 8-bit grayscale PNG with map_server's colours:
/// free white (254), occupied black (0), unknown grey (205).
///
/// # Panics
///
/// If the grid has no cells or is wider or taller than `u32::MAX`.
pub fn encode_png(map: &GridMap) -> Vec<u8> {
    let mut data = Vec::with_capacity(map.width() * map.height());
    for row in (0..map.height()).rev() {
        for col in 0..map.width() {
            data.push(match map.cells()[map.index(col, row)] {
                Cell::Free => 254,
                Cell::Occupied => 0,
                Cell::Unknown => 205,
            });
        }
    }
    let side = |n: usize| u32::try_from(n).expect("a PNG side fits in 32 bits");
    encode_gray8(side(map.width()), side(map.height()), &data)
        .expect("a grid with cells encodes into a Vec")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes a PNG without transformations: size, colour type, bit
    /// depth, palette and the raw rows.
    fn decode(
        bytes: &[u8],
    ) -> (
        u32,
        u32,
        png::ColorType,
        png::BitDepth,
        Option<Vec<u8>>,
        Vec<u8>,
    ) {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        decoder.set_transformations(png::Transformations::IDENTITY);
        let mut reader = decoder.read_info().unwrap();
        let palette = reader.info().palette.as_ref().map(|p| p.to_vec());
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let frame = reader.next_frame(&mut buf).unwrap();
        buf.truncate(frame.buffer_size());
        (
            frame.width,
            frame.height,
            frame.color_type,
            frame.bit_depth,
            palette,
            buf,
        )
    }

    #[test]
    fn gray8_round_trips_rows_top_down() {
        let png = encode_gray8(3, 2, &[0, 128, 255, 1, 2, 3]).unwrap();
        let (w, h, color, depth, _, pixels) = decode(&png);
        assert_eq!(
            (w, h, color, depth),
            (3, 2, png::ColorType::Grayscale, png::BitDepth::Eight)
        );
        assert_eq!(pixels, [0, 128, 255, 1, 2, 3]);
    }

    #[test]
    fn gray16_keeps_every_sample() {
        let samples = [0u16, 1, 0x1234, 65535];
        let png = encode_gray16(2, 2, &samples).unwrap();
        let (w, h, color, depth, _, bytes) = decode(&png);
        assert_eq!(
            (w, h, color, depth),
            (2, 2, png::ColorType::Grayscale, png::BitDepth::Sixteen)
        );
        let back: Vec<u16> = bytes
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(back, samples);
    }

    #[test]
    fn indexed_keeps_indices_and_palette() {
        let palette = [0x80, 0x80, 0x80, 0xff, 0xff, 0xff, 0x3c, 0xb0, 0x43];
        let png = encode_indexed(2, 2, &palette, &[0, 1, 2, 1]).unwrap();
        let (w, h, color, _, pal, pixels) = decode(&png);
        assert_eq!((w, h, color), (2, 2, png::ColorType::Indexed));
        assert_eq!(pal.unwrap(), palette);
        assert_eq!(pixels, [0, 1, 2, 1]);
    }

    #[test]
    fn wrong_sizes_are_errors_not_images() {
        assert!(encode_gray8(3, 2, &[0; 5]).is_err());
        assert!(encode_gray8(0, 2, &[]).is_err());
        assert!(encode_gray16(2, 2, &[0; 3]).is_err());
        assert!(encode_indexed(2, 1, &[0, 0, 0], &[0]).is_err());
    }

    #[test]
    fn grid_png_is_north_up_in_map_server_colours() {
        let mut m = GridMap::new(2, 2, 0.1, (0.0, 0.0), Cell::Free);
        m.set(0, 0, Cell::Occupied);
        m.set(1, 1, Cell::Unknown);
        let (_, _, _, _, _, pixels) = decode(&encode_png(&m));
        // Top row (grid row 1) first.
        assert_eq!(pixels, [254, 205, 0, 254]);
    }
}
