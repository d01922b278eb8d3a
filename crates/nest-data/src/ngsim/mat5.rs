//! A small reader for MATLAB **level-5** MAT-files (what MATLAB's `save -v6` and `save -v7`
//! and `scipy.io.savemat` write), enough for the NGSIM-layout files: numeric arrays of every
//! class and cell arrays of them, compressed or not, either byte order.
//!
//! The layout follows MathWorks, *MAT-File Format* (`matfile_format.pdf`, "Level 5 MAT-File
//! Format"):
//!
//! - a **128-byte header**: 116 bytes of text (`MATLAB 5.0 MAT-file, ...`), 8 bytes of
//!   subsystem-data offset, a 2-byte version (`0x0100`) and a 2-byte endian indicator, the
//!   characters `MI` written as one 16-bit value (so the bytes read `IM` in a little-endian file
//!   and `MI` in a big-endian one);
//! - then **data elements**, each an 8-byte tag (`u32` data type, `u32` number of bytes) and its
//!   data, padded to a multiple of 8 bytes; the **small data element format** packs a tag and up
//!   to 4 bytes of data into 8 bytes (the upper 16 bits of the first `u32` are the byte count,
//!   the lower 16 the type);
//! - a top-level element is `miMATRIX` (14), one variable, or `miCOMPRESSED` (15), a zlib
//!   stream holding one `miMATRIX` element (level 7; not followed by padding);
//! - an `miMATRIX` holds sub-elements: *array flags* (`miUINT32`, 8 bytes: class in the low byte,
//!   flags `complex` 0x08 / `global` 0x04 / `logical` 0x02 in the next one), *dimensions*
//!   (`miINT32`, at least 2), *array name* (`miINT8`), then for a numeric class the *real part*
//!   (and the *imaginary part* when complex) and for `mxCELL_CLASS` (1) one `miMATRIX` per cell
//!   in column-major order. MATLAB stores numeric data in the narrowest type that holds it
//!   exactly (a `double` array of small integers as `miUINT8`, ...): every numeric storage type
//!   is read and converted to `f64` on access. An `miMATRIX` of 0 bytes is an empty array.
//!
//! Not read: level-4 files, and **v7.3** files, which are HDF5 files with a 512-byte user block;
//! both are recognised and rejected with an error that says what they are (re-save with
//! `save -v7`, or `scipy.io.savemat`). Structures, objects, character and sparse arrays are
//! recognised and kept as [`MatArray::Other`] with their class and dimensions, their content
//! skipped.
//!
//! # Shapes
//! Arrays are column-major like MATLAB: element `(r, c)` of an `m × n` array is at
//! `c · m + r`; a cell array `{k, v}` of an `m × n` cell likewise.
//!
//! # Errors
//! A malformed file is a [`DataError::Binary`] with the file, the byte offset of the top-level
//! element and the element path (`variable "traj" > dimensions`); an element inside compressed
//! data also gives its offset in the decompressed stream. No input panics: every length is
//! checked against the bytes present before anything is allocated from it, and cells nest at
//! most [`MAX_DEPTH`] deep.

use std::io::Read;
use std::path::Path;

use crate::error::{DataError, Result};

/// Deepest nesting of cell arrays read.
pub const MAX_DEPTH: usize = 16;

const HEADER_LEN: usize = 128;
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;

/// `mxCELL_CLASS`.
pub const CLASS_CELL: u8 = 1;
/// `mxDOUBLE_CLASS`.
pub const CLASS_DOUBLE: u8 = 6;
/// `mxSINGLE_CLASS`.
pub const CLASS_SINGLE: u8 = 7;

/// The MATLAB name of an array class code (`mxDOUBLE_CLASS` = 6 is `"double"`, ...).
pub fn class_name(class: u8) -> &'static str {
    match class {
        1 => "cell",
        2 => "struct",
        3 => "object",
        4 => "char",
        5 => "sparse",
        6 => "double",
        7 => "single",
        8 => "int8",
        9 => "uint8",
        10 => "int16",
        11 => "uint16",
        12 => "int32",
        13 => "uint32",
        14 => "int64",
        15 => "uint64",
        _ => "unknown",
    }
}

/// One top-level variable of a MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatVariable {
    /// The variable's name.
    pub name: String,
    /// Byte offset of its top-level element in the file.
    pub offset: u64,
    /// Whether it was stored in an `miCOMPRESSED` element.
    pub compressed: bool,
    /// Its value.
    pub value: MatArray,
}

/// An array of a MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub enum MatArray {
    /// A numeric (or logical) array.
    Numeric(NumericArray),
    /// A cell array.
    Cell(CellArray),
    /// An array of a class this reader does not decode (struct, object, char, sparse, ...).
    Other {
        /// The class code (see [`class_name`]).
        class: u8,
        /// Its dimensions.
        dims: Vec<usize>,
    },
}

impl MatArray {
    /// The dimensions.
    pub fn dims(&self) -> &[usize] {
        match self {
            MatArray::Numeric(a) => &a.dims,
            MatArray::Cell(c) => &c.dims,
            MatArray::Other { dims, .. } => dims,
        }
    }

    /// The class code.
    pub fn class(&self) -> u8 {
        match self {
            MatArray::Numeric(a) => a.class,
            MatArray::Cell(_) => CLASS_CELL,
            MatArray::Other { class, .. } => *class,
        }
    }

    /// Whether the array has no element.
    pub fn is_empty(&self) -> bool {
        self.dims().contains(&0)
    }
}

/// Numeric data in the type it was stored in.
#[derive(Debug, Clone, PartialEq)]
pub enum NumericData {
    /// `miINT8`.
    I8(Vec<i8>),
    /// `miUINT8`.
    U8(Vec<u8>),
    /// `miINT16`.
    I16(Vec<i16>),
    /// `miUINT16`.
    U16(Vec<u16>),
    /// `miINT32`.
    I32(Vec<i32>),
    /// `miUINT32`.
    U32(Vec<u32>),
    /// `miINT64`.
    I64(Vec<i64>),
    /// `miUINT64`.
    U64(Vec<u64>),
    /// `miSINGLE`.
    F32(Vec<f32>),
    /// `miDOUBLE`.
    F64(Vec<f64>),
}

impl NumericData {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            NumericData::I8(v) => v.len(),
            NumericData::U8(v) => v.len(),
            NumericData::I16(v) => v.len(),
            NumericData::U16(v) => v.len(),
            NumericData::I32(v) => v.len(),
            NumericData::U32(v) => v.len(),
            NumericData::I64(v) => v.len(),
            NumericData::U64(v) => v.len(),
            NumericData::F32(v) => v.len(),
            NumericData::F64(v) => v.len(),
        }
    }

    /// Whether there is no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as `f64` (64-bit integers beyond 2^53 are rounded).
    pub fn get(&self, i: usize) -> Option<f64> {
        Some(match self {
            NumericData::I8(v) => f64::from(*v.get(i)?),
            NumericData::U8(v) => f64::from(*v.get(i)?),
            NumericData::I16(v) => f64::from(*v.get(i)?),
            NumericData::U16(v) => f64::from(*v.get(i)?),
            NumericData::I32(v) => f64::from(*v.get(i)?),
            NumericData::U32(v) => f64::from(*v.get(i)?),
            NumericData::I64(v) => *v.get(i)? as f64,
            NumericData::U64(v) => *v.get(i)? as f64,
            NumericData::F32(v) => f64::from(*v.get(i)?),
            NumericData::F64(v) => *v.get(i)?,
        })
    }

    /// The MAT data type name of the storage (`"miUINT8"`, ...).
    pub fn storage_name(&self) -> &'static str {
        match self {
            NumericData::I8(_) => "miINT8",
            NumericData::U8(_) => "miUINT8",
            NumericData::I16(_) => "miINT16",
            NumericData::U16(_) => "miUINT16",
            NumericData::I32(_) => "miINT32",
            NumericData::U32(_) => "miUINT32",
            NumericData::I64(_) => "miINT64",
            NumericData::U64(_) => "miUINT64",
            NumericData::F32(_) => "miSINGLE",
            NumericData::F64(_) => "miDOUBLE",
        }
    }
}

/// A numeric array: class, dimensions and the real part, column-major.
#[derive(Debug, Clone, PartialEq)]
pub struct NumericArray {
    /// The class code (6 `double`, 7 `single`, 8..15 integers).
    pub class: u8,
    /// Dimensions (at least 2).
    pub dims: Vec<usize>,
    /// Whether the array had an imaginary part (read past, not kept).
    pub complex: bool,
    /// Whether the logical flag is set.
    pub logical: bool,
    /// The real part, `prod(dims)` values, column-major.
    pub data: NumericData,
}

impl NumericArray {
    /// Number of rows (the first dimension).
    pub fn rows(&self) -> usize {
        self.dims.first().copied().unwrap_or(0)
    }

    /// Number of columns (the product of the dimensions after the first).
    pub fn cols(&self) -> usize {
        self.dims.iter().skip(1).product()
    }

    /// Element `(r, c)` (0-based), column-major.
    pub fn get(&self, r: usize, c: usize) -> Option<f64> {
        if r >= self.rows() {
            return None;
        }
        self.data.get(c.checked_mul(self.rows())?.checked_add(r)?)
    }
}

/// A cell array, column-major.
#[derive(Debug, Clone, PartialEq)]
pub struct CellArray {
    /// Dimensions (at least 2).
    pub dims: Vec<usize>,
    /// `prod(dims)` cells, column-major.
    pub cells: Vec<MatArray>,
}

impl CellArray {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.dims.first().copied().unwrap_or(0)
    }

    /// Number of columns (the product of the dimensions after the first).
    pub fn cols(&self) -> usize {
        self.dims.iter().skip(1).product()
    }

    /// Cell `{r, c}` (0-based).
    pub fn get(&self, r: usize, c: usize) -> Option<&MatArray> {
        if r >= self.rows() {
            return None;
        }
        self.cells.get(c.checked_mul(self.rows())?.checked_add(r)?)
    }
}

/// Where an error happened inside one top-level element.
struct Failure {
    /// Offset in the buffer being parsed (the file, or the decompressed stream).
    at: usize,
    /// Element path.
    element: String,
    message: String,
}

type Parsed<T> = std::result::Result<T, Failure>;

fn fail<T>(at: usize, element: &str, message: impl Into<String>) -> Parsed<T> {
    Err(Failure {
        at,
        element: element.to_string(),
        message: message.into(),
    })
}

/// A byte buffer in the file's byte order.
#[derive(Clone, Copy)]
struct Buf<'a> {
    bytes: &'a [u8],
    big_endian: bool,
}

/// One data element: its type, data and where the next element starts.
struct Element<'a> {
    ty: u32,
    start: usize,
    data: &'a [u8],
    /// Offset of `data` in the buffer.
    data_at: usize,
    next: usize,
}

impl<'a> Buf<'a> {
    fn u32_at(&self, pos: usize) -> Option<u32> {
        let b: [u8; 4] = self.bytes.get(pos..pos.checked_add(4)?)?.try_into().ok()?;
        Some(if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    /// The element at `pos`. Its data is padded to 8 bytes, except for an `miCOMPRESSED` one.
    fn element(&self, pos: usize, element: &str) -> Parsed<Element<'a>> {
        let Some(first) = self.u32_at(pos) else {
            return fail(pos, element, "truncated data element tag");
        };
        if first >> 16 != 0 {
            // Small data element: 2-byte count, 2-byte type, 4 bytes of data.
            let (n, ty) = ((first >> 16) as usize, first & 0xFFFF);
            if n > 4 {
                return fail(
                    pos,
                    element,
                    format!("small data element claims {n} bytes (at most 4)"),
                );
            }
            let Some(data) = self.bytes.get(pos + 4..pos + 4 + n) else {
                return fail(pos, element, "truncated small data element");
            };
            if self.bytes.len() < pos + 8 {
                return fail(pos, element, "truncated small data element");
            }
            return Ok(Element {
                ty,
                start: pos,
                data,
                data_at: pos + 4,
                next: pos + 8,
            });
        }
        let Some(n) = self.u32_at(pos + 4) else {
            return fail(pos, element, "truncated data element tag");
        };
        let n = n as usize;
        let data_at = pos + 8;
        let Some(data) = data_at
            .checked_add(n)
            .and_then(|end| self.bytes.get(data_at..end))
        else {
            return fail(
                pos,
                element,
                format!(
                    "element of type {first} claims {n} bytes, {} remain",
                    self.bytes.len().saturating_sub(data_at)
                ),
            );
        };
        let padded = if first == MI_COMPRESSED {
            n
        } else {
            n.div_ceil(8) * 8
        };
        Ok(Element {
            ty: first,
            start: pos,
            data,
            data_at,
            next: (data_at + padded).min(self.bytes.len()),
        })
    }
}

/// Parses every variable of a level-5 MAT-file; `path` names the file in errors.
///
/// # Errors
/// [`DataError::Binary`] for a file that is not level 5 (v7.3 / HDF5 and level 4 are named as
/// such) or is malformed; see the [module docs](self).
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Vec<MatVariable>> {
    let binary = |offset: usize, element: &str, message: String| DataError::Binary {
        path: path.to_path_buf(),
        offset: offset as u64,
        element: element.to_string(),
        message,
    };
    if bytes.starts_with(HDF5_SIGNATURE)
        || bytes.get(512..520) == Some(HDF5_SIGNATURE.as_slice())
        || bytes.starts_with(b"MATLAB 7.3")
    {
        return Err(binary(
            0,
            "header",
            "a MATLAB v7.3 MAT-file (HDF5), which is not read: re-save it as level 5 \
             (MATLAB `save(name, 'traj', 'tracks', '-v7')`, or scipy.io.savemat)"
                .into(),
        ));
    }
    if bytes.len() < HEADER_LEN {
        return Err(binary(
            0,
            "header",
            format!(
                "{} bytes, shorter than the 128-byte level-5 header",
                bytes.len()
            ),
        ));
    }
    let big_endian = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        _ => {
            return Err(binary(
                126,
                "header",
                "no endian indicator: not a level-5 MAT-file (level-4 files are not read)".into(),
            ));
        }
    };
    let buf = Buf { bytes, big_endian };
    let version = if big_endian {
        u16::from_be_bytes([bytes[124], bytes[125]])
    } else {
        u16::from_le_bytes([bytes[124], bytes[125]])
    };
    if version != 0x0100 {
        return Err(binary(
            124,
            "header",
            format!("version {version:#06x}, expected 0x0100 (level 5)"),
        ));
    }
    let mut vars = Vec::new();
    let mut pos = HEADER_LEN;
    while pos < bytes.len() {
        if bytes.len() - pos < 8 {
            if bytes[pos..].iter().all(|&b| b == 0) {
                break; // trailing padding
            }
            return Err(binary(
                pos,
                "top level",
                "truncated data element tag".into(),
            ));
        }
        let el = buf
            .element(pos, "top level")
            .map_err(|f| binary(f.at, &f.element, f.message))?;
        match el.ty {
            MI_MATRIX => {
                let (name, value) = matrix(buf, &el, 0, "variable")
                    .map_err(|f| binary(f.at, &f.element, f.message))?;
                vars.push(MatVariable {
                    name,
                    offset: pos as u64,
                    compressed: false,
                    value,
                });
            }
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(el.data)
                    .read_to_end(&mut inflated)
                    .map_err(|e| binary(pos, "compressed element", format!("zlib stream: {e}")))?;
                let inner = Buf {
                    bytes: &inflated,
                    big_endian,
                };
                let at_inner = |f: Failure| {
                    binary(
                        pos,
                        &f.element,
                        format!("{} (at byte {} of the decompressed data)", f.message, f.at),
                    )
                };
                let iel = inner.element(0, "compressed element").map_err(at_inner)?;
                if iel.ty != MI_MATRIX {
                    return Err(binary(
                        pos,
                        "compressed element",
                        format!("holds an element of type {}, not miMATRIX (14)", iel.ty),
                    ));
                }
                let (name, value) = matrix(inner, &iel, 0, "variable").map_err(at_inner)?;
                vars.push(MatVariable {
                    name,
                    offset: pos as u64,
                    compressed: true,
                    value,
                });
            }
            // Other top-level elements (and zero tags, padding some writers leave) carry no
            // variable.
            _ => {}
        }
        if el.next <= pos {
            break;
        }
        pos = el.next;
    }
    Ok(vars)
}

/// Parses an `miMATRIX` element into its name and value.
fn matrix(buf: Buf, el: &Element, depth: usize, context: &str) -> Parsed<(String, MatArray)> {
    if depth > MAX_DEPTH {
        return fail(
            el.start,
            context,
            format!("cell arrays nested deeper than {MAX_DEPTH}"),
        );
    }
    if el.data.is_empty() {
        return Ok((
            String::new(),
            MatArray::Numeric(NumericArray {
                class: CLASS_DOUBLE,
                dims: vec![0, 0],
                complex: false,
                logical: false,
                data: NumericData::F64(Vec::new()),
            }),
        ));
    }
    // Sub-elements are parsed within the matrix's own data.
    let sub = Buf {
        bytes: el.data,
        big_endian: buf.big_endian,
    };
    let base = el.data_at;
    let shift = |f: Failure| Failure {
        at: f.at + base,
        ..f
    };
    let flags_el = sub
        .element(0, &format!("{context} > array flags"))
        .map_err(shift)?;
    if flags_el.ty != MI_UINT32 || flags_el.data.len() != 8 {
        return fail(
            base,
            &format!("{context} > array flags"),
            format!(
                "expected miUINT32 of 8 bytes, found type {} of {} bytes",
                flags_el.ty,
                flags_el.data.len()
            ),
        );
    }
    let flags = Buf {
        bytes: flags_el.data,
        big_endian: buf.big_endian,
    }
    .u32_at(0)
    .unwrap_or(0);
    let class = (flags & 0xFF) as u8;
    let complex = flags & 0x0800 != 0;
    let logical = flags & 0x0200 != 0;

    let dims_ctx = format!("{context} > dimensions");
    let dims_el = sub.element(flags_el.next, &dims_ctx).map_err(shift)?;
    if dims_el.ty != MI_INT32 || dims_el.data.len() % 4 != 0 || dims_el.data.len() < 8 {
        return fail(
            base + dims_el.start,
            &dims_ctx,
            format!(
                "expected at least 2 miINT32 values, found type {} of {} bytes",
                dims_el.ty,
                dims_el.data.len()
            ),
        );
    }
    let mut dims = Vec::with_capacity(dims_el.data.len() / 4);
    for k in 0..dims_el.data.len() / 4 {
        let d = Buf {
            bytes: dims_el.data,
            big_endian: buf.big_endian,
        }
        .u32_at(4 * k)
        .unwrap_or(0) as i32;
        if d < 0 {
            return fail(
                base + dims_el.data_at,
                &dims_ctx,
                format!("negative dimension {d}"),
            );
        }
        dims.push(d as usize);
    }
    let Some(count) = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d)) else {
        return fail(
            base + dims_el.data_at,
            &dims_ctx,
            format!("dimensions {dims:?} overflow"),
        );
    };

    let name_ctx = format!("{context} > array name");
    let name_el = sub.element(dims_el.next, &name_ctx).map_err(shift)?;
    if !matches!(name_el.ty, MI_INT8 | MI_UINT8 | MI_UTF8) {
        return fail(
            base + name_el.start,
            &name_ctx,
            format!("expected miINT8, found type {}", name_el.ty),
        );
    }
    let name = String::from_utf8_lossy(name_el.data).into_owned();
    let context = if name.is_empty() {
        context.to_string()
    } else {
        format!("{context} {name:?}")
    };

    match class {
        // An empty array may come without a real part.
        6..=15 if count == 0 && name_el.next >= el.data.len() => Ok((
            name,
            MatArray::Numeric(NumericArray {
                class,
                dims,
                complex,
                logical,
                data: NumericData::F64(Vec::new()),
            }),
        )),
        6..=15 => {
            let real_ctx = format!("{context} > real part");
            let real_el = sub.element(name_el.next, &real_ctx).map_err(shift)?;
            let Some(data) = numeric(&real_el, buf.big_endian) else {
                return fail(
                    base + real_el.start,
                    &real_ctx,
                    format!(
                        "type {} of {} bytes is not numeric data",
                        real_el.ty,
                        real_el.data.len()
                    ),
                );
            };
            if data.len() != count {
                return fail(
                    base + real_el.start,
                    &real_ctx,
                    format!("{} values for dimensions {dims:?}", data.len()),
                );
            }
            if complex {
                let imag_ctx = format!("{context} > imaginary part");
                let imag_el = sub.element(real_el.next, &imag_ctx).map_err(shift)?;
                if numeric(&imag_el, buf.big_endian).map(|d| d.len()) != Some(count) {
                    return fail(
                        base + imag_el.start,
                        &imag_ctx,
                        format!("not {count} numeric values"),
                    );
                }
            }
            Ok((
                name,
                MatArray::Numeric(NumericArray {
                    class,
                    dims,
                    complex,
                    logical,
                    data,
                }),
            ))
        }
        CLASS_CELL => {
            // Each cell is an element of at least 8 bytes: cap the allocation by what is there.
            let mut cells = Vec::with_capacity(count.min(el.data.len() / 8));
            let mut pos = name_el.next;
            for k in 0..count {
                let cell_ctx = format!("{context} > cell {}", k + 1);
                if pos >= el.data.len() {
                    return fail(
                        base + pos.min(el.data.len()),
                        &cell_ctx,
                        format!("missing: the cell array has {count} cells, {k} present"),
                    );
                }
                let cel = sub.element(pos, &cell_ctx).map_err(shift)?;
                if cel.ty != MI_MATRIX {
                    return fail(
                        base + cel.start,
                        &cell_ctx,
                        format!("expected miMATRIX, found type {}", cel.ty),
                    );
                }
                let (_, value) = matrix(sub, &cel, depth + 1, &cell_ctx).map_err(shift)?;
                cells.push(value);
                if cel.next <= pos {
                    return fail(base + pos, &cell_ctx, "element does not advance");
                }
                pos = cel.next;
            }
            Ok((name, MatArray::Cell(CellArray { dims, cells })))
        }
        _ => Ok((name, MatArray::Other { class, dims })),
    }
}

/// Decodes numeric element data in its storage type.
fn numeric(el: &Element, big_endian: bool) -> Option<NumericData> {
    macro_rules! decode {
        ($t:ty, $variant:ident) => {{
            const N: usize = std::mem::size_of::<$t>();
            if el.data.len() % N != 0 {
                return None;
            }
            NumericData::$variant(
                el.data
                    .chunks_exact(N)
                    .map(|c| {
                        let mut b = [0u8; N];
                        b.copy_from_slice(c);
                        if big_endian {
                            <$t>::from_be_bytes(b)
                        } else {
                            <$t>::from_le_bytes(b)
                        }
                    })
                    .collect(),
            )
        }};
    }
    Some(match el.ty {
        MI_INT8 => NumericData::I8(el.data.iter().map(|&b| b as i8).collect()),
        MI_UINT8 => NumericData::U8(el.data.to_vec()),
        MI_INT16 => decode!(i16, I16),
        MI_UINT16 => decode!(u16, U16),
        MI_INT32 => decode!(i32, I32),
        MI_UINT32 => decode!(u32, U32),
        MI_SINGLE => decode!(f32, F32),
        MI_DOUBLE => decode!(f64, F64),
        MI_INT64 => decode!(i64, I64),
        MI_UINT64 => decode!(u64, U64),
        _ => return None,
    })
}

/// Finds variable `name`.
pub fn find<'a>(vars: &'a [MatVariable], name: &str) -> Option<&'a MatVariable> {
    vars.iter().find(|v| v.name == name)
}

#[cfg(test)]
mod tests {
    //! Hand-assembled level-5 files: narrow storage types, small data elements, big-endian.
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// Writes a tag + data + padding.
    fn element(out: &mut Vec<u8>, ty: u32, data: &[u8], be: bool) {
        let w = |v: u32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
        if data.len() <= 4 && ty != MI_MATRIX {
            out.extend(w(((data.len() as u32) << 16) | ty));
            out.extend(data);
            out.extend(std::iter::repeat_n(0, 4 - data.len()));
            return;
        }
        out.extend(w(ty));
        out.extend(w(data.len() as u32));
        out.extend(data);
        out.extend(std::iter::repeat_n(
            0,
            data.len().div_ceil(8) * 8 - data.len(),
        ));
    }

    fn header(be: bool) -> Vec<u8> {
        let mut h = b"MATLAB 5.0 MAT-file, written by a nest-data unit test".to_vec();
        h.resize(116, b' ');
        h.extend([0u8; 8]);
        if be {
            h.extend([0x01, 0x00]);
            h.extend(b"MI");
        } else {
            h.extend([0x00, 0x01]);
            h.extend(b"IM");
        }
        h
    }

    /// A `double` 2x3 matrix stored with `ty` elements of the given encoded values.
    fn double_matrix(name: &str, ty: u32, values: &[u8], be: bool) -> Vec<u8> {
        let w = |v: u32| if be { v.to_be_bytes() } else { v.to_le_bytes() };
        let mut m = Vec::new();
        let mut flags = Vec::new();
        flags.extend(w(u32::from(CLASS_DOUBLE)));
        flags.extend(w(0));
        element(&mut m, MI_UINT32, &flags, be);
        let mut dims = Vec::new();
        dims.extend(w(2));
        dims.extend(w(3));
        element(&mut m, MI_INT32, &dims, be);
        element(&mut m, MI_INT8, name.as_bytes(), be);
        element(&mut m, ty, values, be);
        let mut out = Vec::new();
        element(&mut out, MI_MATRIX, &m, be);
        out
    }

    #[test]
    fn doubles_stored_as_narrow_types_read_back_as_values() {
        // [1 3 5; 2 4 6] column-major: 1, 2, 3, 4, 5, 6.
        let mut file = header(false);
        file.extend(double_matrix("a", MI_UINT8, &[1, 2, 3, 4, 5, 6], false));
        let i16s: Vec<u8> = [-1i16, 2, -300, 4, 5, 32000]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        file.extend(double_matrix("bb", MI_INT16, &i16s, false));
        let vars = parse(Path::new("t.mat"), &file).unwrap();
        assert_eq!(vars.len(), 2);
        let MatArray::Numeric(a) = &vars[0].value else {
            panic!()
        };
        assert_eq!(vars[0].name, "a");
        assert_eq!((a.rows(), a.cols(), a.class), (2, 3, CLASS_DOUBLE));
        assert_eq!(a.data.storage_name(), "miUINT8");
        assert_eq!(a.get(1, 2), Some(6.0));
        assert_eq!(a.get(0, 1), Some(3.0));
        assert_eq!(a.get(2, 0), None);
        let MatArray::Numeric(b) = &find(&vars, "bb").unwrap().value else {
            panic!()
        };
        assert_eq!(b.get(0, 1), Some(-300.0));
        assert_eq!(b.get(1, 2), Some(32000.0));
    }

    #[test]
    fn empty_arrays_with_or_without_a_real_part_and_zero_byte_matrices_are_empty() {
        let w = |v: u32| v.to_le_bytes();
        let empty = |with_real: bool| {
            let mut m = Vec::new();
            element(&mut m, MI_UINT32, &[w(6), w(0)].concat(), false);
            element(&mut m, MI_INT32, &[w(0), w(0)].concat(), false);
            element(&mut m, MI_INT8, b"e", false);
            if with_real {
                element(&mut m, MI_DOUBLE, &[], false);
            }
            m
        };
        // A 1 x 3 cell: an empty array with a real part, one without, a 0-byte miMATRIX.
        let mut cell = Vec::new();
        element(&mut cell, MI_UINT32, &[w(1), w(0)].concat(), false);
        element(&mut cell, MI_INT32, &[w(1), w(3)].concat(), false);
        element(&mut cell, MI_INT8, b"c", false);
        element(&mut cell, MI_MATRIX, &empty(true), false);
        element(&mut cell, MI_MATRIX, &empty(false), false);
        cell.extend(w(MI_MATRIX));
        cell.extend(w(0));
        let mut file = header(false);
        element(&mut file, MI_MATRIX, &cell, false);
        let vars = parse(Path::new("e.mat"), &file).unwrap();
        let MatArray::Cell(c) = &vars[0].value else {
            panic!()
        };
        assert_eq!((c.rows(), c.cols()), (1, 3));
        assert!(c.cells.iter().all(MatArray::is_empty));
        assert!(c.get(0, 2).is_some() && c.get(0, 3).is_none());
    }

    #[test]
    fn big_endian_files_read_the_same_values() {
        let mut file = header(true);
        let f64s: Vec<u8> = [0.5f64, -1.25, 3.0, 4.0, 1e10, -0.0]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        file.extend(double_matrix("x", MI_DOUBLE, &f64s, true));
        let vars = parse(Path::new("be.mat"), &file).unwrap();
        let MatArray::Numeric(x) = &vars[0].value else {
            panic!()
        };
        assert_eq!(x.get(1, 0), Some(-1.25));
        assert_eq!(x.get(0, 2), Some(1e10));
    }

    #[test]
    fn v73_level4_truncated_and_lying_files_are_errors_not_panics() {
        let mut hdf = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".to_vec();
        hdf.resize(600, 0);
        hdf[512..520].copy_from_slice(HDF5_SIGNATURE);
        let e = parse(Path::new("v73.mat"), &hdf).unwrap_err().to_string();
        assert!(e.contains("v7.3") && e.contains("v73.mat"), "{e}");
        let e = parse(Path::new("v4.mat"), &[0u8; 200])
            .unwrap_err()
            .to_string();
        assert!(e.contains("level-4"), "{e}");
        let mut file = header(false);
        file.extend(double_matrix("a", MI_UINT8, &[1, 2, 3, 4, 5, 6], false));
        for cut in 129..file.len() {
            let _ = parse(Path::new("cut.mat"), &file[..cut]);
        }
        // A real part with 5 values for 2 x 3 dimensions.
        let mut bad = header(false);
        bad.extend(double_matrix("a", MI_UINT8, &[1, 2, 3, 4, 5], false));
        let e = parse(Path::new("bad.mat"), &bad).unwrap_err().to_string();
        assert!(
            e.contains("bad.mat: byte 176") && e.contains("real part"),
            "{e}"
        );
        // Every single-byte corruption of a valid file parses or fails cleanly.
        for i in 128..file.len() {
            for v in [0u8, 0x7F, 0xFF] {
                let mut f = file.clone();
                f[i] = v;
                let _ = parse(Path::new("flip.mat"), &f);
            }
        }
    }
}
