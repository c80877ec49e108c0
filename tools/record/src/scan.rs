//! The data section of an MCAP file, record by record, with chunks opened here: decompressed
//! into a buffer of exactly the size the chunk header claims (bounded by
//! [`MAX_CHUNK_BYTES`]), checked against the chunk's CRC, and parsed with every record length
//! bounded by the bytes at hand. mcap's own `MessageStream` trusts lengths inside a chunk, and
//! a damaged one makes it try to allocate exabytes; reading and recovery both go through here.

use mcap::read::{LinearReader, Options};
use mcap::records::{ChunkHeader, Record};

/// Largest chunk, uncompressed, that is opened: the recorder closes its chunks at 8 MiB (plus
/// one frame).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Why a chunk cannot be used, if it cannot.
pub fn check_chunk_header(header: &ChunkHeader) -> Result<(), String> {
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "a chunk claims {} bytes uncompressed (at most {MAX_CHUNK_BYTES} are accepted)",
            header.uncompressed_size
        ));
    }
    Ok(())
}

/// Every record of one chunk, or why it cannot be used whole.
pub fn open_chunk(header: &ChunkHeader, data: &[u8]) -> Result<Vec<Record<'static>>, String> {
    check_chunk_header(header)?;
    let size = header.uncompressed_size as usize;
    let content = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size)
            .map_err(|error| format!("its zstd data does not decompress ({error})"))?,
        other => return Err(format!("its compression {other:?} is not supported")),
    };
    if content.len() != size {
        return Err(format!(
            "it holds {} bytes, its header says {size}",
            content.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&content);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "its CRC is {crc:08x}, its header says {:08x}",
                header.uncompressed_crc
            ));
        }
    }
    LinearReader::sans_magic(&content)
        .map(|record| {
            record
                .map(Record::into_owned)
                .map_err(|error| format!("a record in it is damaged ({error})"))
        })
        .collect()
}

/// Where a scan stopped short of the data's end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stopped {
    /// Records read before it.
    pub records: usize,
    /// Complete chunks read before it.
    pub chunks: usize,
    /// What was wrong.
    pub what: String,
}

/// How a scan ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScanEnd {
    /// The data-end record was reached: the data section is complete.
    DataEnd,
    /// The file ended (or the rest could not be read) before it.
    Stopped(Stopped),
}

/// Visit every record of the data section in file order — a chunk's records in place of the
/// chunk, and only once the whole chunk is known to be good — until the data-end record or the
/// first record that is cut off or damaged. `bytes` starts with the MCAP magic.
pub fn scan(bytes: &[u8], mut visit: impl FnMut(Record<'_>)) -> Result<ScanEnd, String> {
    let reader = LinearReader::new_with_options(bytes, Options::IgnoreEndMagic.into())
        .map_err(|error| format!("cannot be read: {error}"))?;
    let mut chunks = 0;
    for (index, record) in reader.enumerate() {
        let stopped = |what: String| {
            Ok(ScanEnd::Stopped(Stopped {
                records: index,
                chunks,
                what,
            }))
        };
        let record = match record {
            Ok(record) => record,
            Err(error) => {
                return stopped(format!("record {index} is cut off or damaged ({error})"))
            }
        };
        match record {
            Record::Chunk { header, data } => match open_chunk(&header, &data) {
                Ok(records) => {
                    chunks += 1;
                    records.into_iter().for_each(&mut visit);
                }
                Err(what) => return stopped(format!("chunk {} is incomplete: {what}", chunks + 1)),
            },
            Record::DataEnd(_) => return Ok(ScanEnd::DataEnd),
            other => visit(other),
        }
    }
    Ok(ScanEnd::Stopped(Stopped {
        records: 0,
        chunks,
        what: "the file ends before its data-end record".to_string(),
    }))
}
