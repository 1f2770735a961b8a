//! The Arrow schema a Parquet file carries for Arrow readers (pyarrow,
//! polars, arrow-rs) under its `ARROW:schema` key: an Arrow IPC schema
//! message (a flatbuffer, length-prefixed as the legacy IPC format is) in
//! base64. It tells them what the Parquet types alone do not: that counts
//! are `uint32`, that text columns are dictionaries with `int8` keys, and
//! the table's metadata. The message is built with the same flatbuffer
//! calls, in the same order, as arrow-rs's IPC writer, so a file written
//! here has the bytes one written through arrow-rs had.

use crate::core::observe::Kind;
use crate::io::plot::base64;
use flatbuffers::{FlatBufferBuilder, TableFinishedWIPOffset, WIPOffset};
use std::collections::BTreeMap;

/// The key-value metadata key Arrow readers look for.
pub(crate) const KEY: &str = "ARROW:schema";

/// Table slots of Arrow's `Schema.fbs` and `Message.fbs`.
mod slot {
    pub const FIELD_NAME: u16 = 4;
    pub const FIELD_TYPE_TYPE: u16 = 8;
    pub const FIELD_TYPE: u16 = 10;
    pub const FIELD_DICTIONARY: u16 = 12;
    pub const FIELD_CHILDREN: u16 = 14;
    pub const SCHEMA_FIELDS: u16 = 6;
    pub const SCHEMA_CUSTOM_METADATA: u16 = 8;
    pub const KEY_VALUE_KEY: u16 = 4;
    pub const KEY_VALUE_VALUE: u16 = 6;
    pub const INT_BIT_WIDTH: u16 = 4;
    pub const INT_IS_SIGNED: u16 = 6;
    pub const FLOATING_POINT_PRECISION: u16 = 4;
    pub const DICTIONARY_ID: u16 = 4;
    pub const DICTIONARY_INDEX_TYPE: u16 = 6;
    pub const MESSAGE_VERSION: u16 = 4;
    pub const MESSAGE_HEADER_TYPE: u16 = 6;
    pub const MESSAGE_HEADER: u16 = 8;
}

/// Arrow's `Type` union tags, `Precision.DOUBLE`, `MessageHeader.Schema`
/// and `MetadataVersion.V5`.
const TYPE_INT: u8 = 2;
const TYPE_FLOATING_POINT: u8 = 3;
const TYPE_UTF8: u8 = 5;
const TYPE_BOOL: u8 = 6;
const PRECISION_DOUBLE: i16 = 2;
const HEADER_SCHEMA: u8 = 1;
const METADATA_V5: i16 = 4;

type Table = WIPOffset<TableFinishedWIPOffset>;

/// The `ARROW:schema` value of a table of non-nullable `columns` with
/// `metadata` (a later duplicate key wins, as in an Arrow schema's map).
pub(crate) fn encode(columns: &[(&str, Kind)], metadata: &[(String, String)]) -> String {
    let mut fbb = FlatBufferBuilder::new();
    let mut dictionaries = 0;
    let fields: Vec<Table> = columns
        .iter()
        .map(|&(name, kind)| field(&mut fbb, name, kind, &mut dictionaries))
        .collect();
    let fields = fbb.create_vector(&fields);
    let metadata: BTreeMap<&str, &str> = metadata
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    let custom = (!metadata.is_empty()).then(|| {
        let pairs: Vec<Table> = metadata
            .iter()
            .map(|(k, v)| {
                let key = fbb.create_string(k);
                let value = fbb.create_string(v);
                let t = fbb.start_table();
                fbb.push_slot_always(slot::KEY_VALUE_KEY, key);
                fbb.push_slot_always(slot::KEY_VALUE_VALUE, value);
                fbb.end_table(t)
            })
            .collect();
        fbb.create_vector(&pairs)
    });
    let t = fbb.start_table();
    fbb.push_slot_always(slot::SCHEMA_FIELDS, fields);
    if let Some(custom) = custom {
        fbb.push_slot_always(slot::SCHEMA_CUSTOM_METADATA, custom);
    }
    let schema = fbb.end_table(t);
    let t = fbb.start_table();
    fbb.push_slot(slot::MESSAGE_VERSION, METADATA_V5, 0);
    fbb.push_slot(slot::MESSAGE_HEADER_TYPE, HEADER_SCHEMA, 0);
    fbb.push_slot_always(slot::MESSAGE_HEADER, schema);
    let message = fbb.end_table(t);
    fbb.finish(message, None);
    let data = fbb.finished_data();
    let mut framed = Vec::with_capacity(data.len() + 8);
    framed.extend([0xff; 4]);
    framed.extend((data.len() as u32).to_le_bytes());
    framed.extend(data);
    base64(&framed)
}

/// One non-nullable field; a text column is a dictionary of `utf8` values
/// with `int8` keys, numbered in column order from 0.
fn field(fbb: &mut FlatBufferBuilder<'_>, name: &str, kind: Kind, dictionaries: &mut i64) -> Table {
    let name = fbb.create_string(name);
    let no_children: [Table; 0] = [];
    // arrow-rs makes the (empty) children before a parametrised type's
    // table and after an empty one's.
    let (tag, kind_table, children) = match kind {
        Kind::Real => {
            let children = fbb.create_vector(&no_children);
            let t = fbb.start_table();
            fbb.push_slot(slot::FLOATING_POINT_PRECISION, PRECISION_DOUBLE, 0);
            (TYPE_FLOATING_POINT, fbb.end_table(t), children)
        }
        Kind::Count => {
            let children = fbb.create_vector(&no_children);
            (TYPE_INT, int(fbb, 32, false), children)
        }
        Kind::Flag | Kind::Text => {
            let t = fbb.start_table();
            let table = fbb.end_table(t);
            let tag = if kind == Kind::Flag {
                TYPE_BOOL
            } else {
                TYPE_UTF8
            };
            (tag, table, fbb.create_vector(&no_children))
        }
    };
    let dictionary = (kind == Kind::Text).then(|| {
        let keys = int(fbb, 8, true);
        let t = fbb.start_table();
        fbb.push_slot(slot::DICTIONARY_ID, *dictionaries, 0);
        fbb.push_slot_always(slot::DICTIONARY_INDEX_TYPE, keys);
        *dictionaries += 1;
        fbb.end_table(t)
    });
    let t = fbb.start_table();
    fbb.push_slot_always(slot::FIELD_NAME, name);
    if let Some(dictionary) = dictionary {
        fbb.push_slot_always(slot::FIELD_DICTIONARY, dictionary);
    }
    fbb.push_slot(slot::FIELD_TYPE_TYPE, tag, 0);
    fbb.push_slot_always(slot::FIELD_CHILDREN, children);
    fbb.push_slot_always(slot::FIELD_TYPE, kind_table);
    fbb.end_table(t)
}

/// An `Int` type table.
fn int(fbb: &mut FlatBufferBuilder<'_>, bits: i32, signed: bool) -> Table {
    let t = fbb.start_table();
    fbb.push_slot(slot::INT_IS_SIGNED, signed, false);
    fbb.push_slot(slot::INT_BIT_WIDTH, bits, 0);
    fbb.end_table(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The schema message equals, byte for byte, what arrow-rs 59.3.3's
    /// `parquet::arrow::encode_arrow_schema` gives for the same Arrow
    /// schema: every column kind, two dictionaries, metadata out of key
    /// order and not ASCII; and without metadata. (The expected strings
    /// were printed by arrow-rs, with `Field::new(name, type, false)`, text
    /// as `Dictionary(Int8, Utf8)`.)
    #[test]
    fn the_schema_is_arrow_rss() {
        let columns = [
            ("ix", Kind::Count),
            ("duty", Kind::Real),
            ("regime", Kind::Text),
            ("diverged", Kind::Flag),
            ("attractor", Kind::Text),
        ];
        let metadata = [("slidemap.y", "f0"), ("slidemap.x", "fs"), ("a", "é ✓")]
            .map(|(k, v)| (k.to_string(), v.to_string()));
        assert_eq!(
            encode(&columns, &metadata),
            concat!(
                "/////zgCAAAUAAAAAAAAAAAACgAOAAwACwAEAAoAAAAUAAAAAAAAAQQACgAMAAAA",
                "CAAEAAoAAAAIAAAAhAAAAAMAAABcAAAALAAAAAQAAAC4////CAAAAAwAAAACAAAA",
                "ZjAAAAoAAABzbGlkZW1hcC55AADc////CAAAAAwAAAACAAAAZnMAAAoAAABzbGlk",
                "ZW1hcC54AAAIAAwACAAEAAgAAAAIAAAAEAAAAAYAAADDqSDinJMAAAEAAABhAAAA",
                "BQAAAEwBAAAEAQAArAAAAGwAAAAEAAAAcP///zwAAAA0AAAAAAAABRAAAAAwAAAA",
                "CAAQAAgABAAIAAAADAAAAAEAAAAAAAAAaP///wgAAAAAAAABAAAAAGD///8JAAAA",
                "YXR0cmFjdG9yAAAAEAAUABAAAAAPAAQAAAAIABAAAAAUAAAADAAAAAAAAAYMAAAA",
                "AAAAAJz///8IAAAAZGl2ZXJnZWQAAAAAEAAYABQAAAAPAAQAEAAIABAAAABAAAAA",
                "NAAAAAAAAAUQAAAANAAAAAgACAAAAAQACAAAAAwAAAAIAAwABAALAAgAAAAIAAAA",
                "AAAAAQAAAAAEAAQABAAAAAYAAAByZWdpbWUAAMz///8YAAAAHAAAAAAAAAMYAAAA",
                "AAAGAAgABgAGAAAAAAACAAAAAAAEAAAAZHV0eQAAAAAQABYAEAAAAA8ABAAAAAgA",
                "EAAAABgAAAAcAAAAAAAAAhgAAAAAAAYACAAEAAYAAAAgAAAAAAAAAAIAAABpeAAA",
            )
        );
        assert_eq!(
            encode(&columns[..2], &[]),
            concat!(
                "/////6wAAAAQAAAAAAAKAAwACgAJAAQACgAAABAAAAAAAQQACAAIAAAABAAIAAAA",
                "BAAAAAIAAABMAAAABAAAAMz///8YAAAAHAAAAAAAAAMYAAAAAAAGAAgABgAGAAAA",
                "AAACAAAAAAAEAAAAZHV0eQAAAAAQABYAEAAAAA8ABAAAAAgAEAAAABgAAAAcAAAA",
                "AAAAAhgAAAAAAAYACAAEAAYAAAAgAAAAAAAAAAIAAABpeAAA",
            )
        );
    }
}
