//! Bit-exact snapshots of in-memory state: the [`Persist`] trait, its byte encoding, and the
//! [`Layout`] fingerprint that says whether a snapshot was written by the same state layout.
//!
//! A restarted service rebuilds each session from its latest snapshot and replays only the log
//! after it (`server/registry.rs`, `docs/service.md`); for that to give the fixes a server that
//! never stopped gives, the state must come back bit for bit — every `f64` as its bits, every
//! scratch buffer, every counter. Serde is not used: the core knows nothing of it (the layering
//! of `ARCHITECTURE.md`), and the encoding here needs no schema beyond the Rust types.
//!
//! Each type lists its fields once, with [`persist_struct!`] or [`persist_enum!`] next to its
//! definition. Both macros destructure the value without `..`, so a field added to a type and
//! not to its list is a compile error, not a snapshot that silently loses it. The encoding is
//! positional (little-endian, lengths as `u64`); [`Layout`] hashes every type's name, fields and
//! field types, so a snapshot written by another layout is recognised and refused (the caller
//! then replays the whole log) rather than decoded into nonsense.
//!
//! No I/O: bytes in memory only.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use nalgebra::SMatrix;

/// Why bytes are not a snapshot of the expected state.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("snapshot byte {at}: {what}")]
pub struct PersistError {
    /// Offset into the bytes.
    pub at: usize,
    /// What was wrong there.
    pub what: String,
}

/// Bytes being written.
#[derive(Debug, Default)]
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    /// An empty writer.
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }

    /// Raw bytes, as they are.
    pub fn raw(&mut self, bytes: &[u8]) {
        self.bytes.extend_from_slice(bytes);
    }

    fn u64(&mut self, v: u64) {
        self.raw(&v.to_le_bytes());
    }
}

/// Bytes being read.
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// Read `bytes` from the start.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    /// An error at the current offset.
    pub fn error(&self, what: impl Into<String>) -> PersistError {
        PersistError { at: self.at, what: what.into() }
    }

    /// The next `n` bytes.
    pub fn raw(&mut self, n: usize) -> Result<&'a [u8], PersistError> {
        if self.bytes.len() - self.at < n {
            return Err(self.error(format!("{n} bytes wanted, {} left", self.bytes.len() - self.at)));
        }
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(out)
    }

    fn array<const K: usize>(&mut self) -> Result<[u8; K], PersistError> {
        let mut out = [0; K];
        out.copy_from_slice(self.raw(K)?);
        Ok(out)
    }

    /// A length, checked against what is left (no element is smaller than `min_size` bytes), so
    /// that a corrupt length cannot ask for an enormous allocation.
    fn len(&mut self, min_size: usize) -> Result<usize, PersistError> {
        let n = u64::from_le_bytes(self.array()?);
        let left = (self.bytes.len() - self.at) as u64;
        if n > left / min_size.max(1) as u64 {
            return Err(self.error(format!("a length of {n} with {left} bytes left")));
        }
        usize::try_from(n).map_err(|_| self.error(format!("a length of {n}")))
    }

    /// Whether every byte was read.
    pub fn finish(&self) -> Result<(), PersistError> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(self.error(format!("{} bytes left over", self.bytes.len() - self.at)))
        }
    }
}

/// A fingerprint of a state layout: FNV-1a (64 bits) over the names of every type, field and
/// variant reached, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout(u64);

impl Default for Layout {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Layout {
    /// Add a name (a type, a field, a variant, a size).
    pub fn name(&mut self, name: &str) {
        for b in name.bytes().chain(std::iter::once(0xff)) {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The fingerprint.
    pub fn value(self) -> u64 {
        self.0
    }

    /// The fingerprint of `T`'s layout.
    pub fn of<T: Persist>() -> u64 {
        let mut layout = Self::default();
        T::layout(&mut layout);
        layout.value()
    }
}

/// State that can be written to bytes and read back bit for bit.
pub trait Persist: Sized {
    /// Append the value.
    fn save(&self, w: &mut Writer);
    /// Read a value written by [`Self::save`].
    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError>;
    /// Add the type's layout (names of its fields and of their types, recursively).
    fn layout(l: &mut Layout);
    /// The smallest number of bytes a value takes (bounds lengths read from corrupt bytes).
    const MIN_SIZE: usize = 1;
}

/// The layout of a field, its type found from a projection (used by [`persist_struct!`]).
pub fn field_layout<S, F: Persist>(_field: fn(&S) -> &F, l: &mut Layout) {
    F::layout(l);
}

/// Bytes of a value.
pub fn to_bytes<T: Persist>(value: &T) -> Vec<u8> {
    let mut w = Writer::new();
    value.save(&mut w);
    w.into_bytes()
}

/// A value from all of `bytes`.
pub fn from_bytes<T: Persist>(bytes: &[u8]) -> Result<T, PersistError> {
    let mut r = Reader::new(bytes);
    let value = T::load(&mut r)?;
    r.finish()?;
    Ok(value)
}

/// `Persist` for a struct: every field listed once, in the order they are written; fields named
/// under `scratch` are not written and come back as their `Default` (buffers whose contents are
/// always overwritten before they are read). A field missing from both lists does not compile.
///
/// `persist_struct!([const D: usize] Block<D> { duration_s, pe } scratch { buffer });`
macro_rules! persist_struct {
    ([$($generics:tt)*] $ty:ty { $($field:ident),* $(,)? } $(scratch { $($scratch:ident),* $(,)? })?) => {
        impl<$($generics)*> $crate::persist::Persist for $ty {
            fn save(&self, w: &mut $crate::persist::Writer) {
                let Self { $($field,)* $($($scratch: _,)*)? } = self;
                $( $crate::persist::Persist::save($field, w); )*
            }

            fn load(r: &mut $crate::persist::Reader<'_>) -> Result<Self, $crate::persist::PersistError> {
                Ok(Self {
                    $($field: $crate::persist::Persist::load(r)?,)*
                    $($($scratch: Default::default(),)*)?
                })
            }

            fn layout(l: &mut $crate::persist::Layout) {
                l.name(stringify!($ty));
                $(
                    l.name(stringify!($field));
                    $crate::persist::field_layout(|s: &Self| &s.$field, l);
                )*
                $($( l.name(concat!("scratch ", stringify!($scratch))); )*)?
            }
        }
    };
}
pub(crate) use persist_struct;

/// `Persist` for an enum: each variant with its tag (a `u8`, never reused) and its fields with
/// their types, as in the enum's definition. A variant or field missing does not compile.
///
/// `persist_enum!([] Motion { 0 => Static { walk: f64 }, 1 => Still, 2 => Moving(f64) });`
macro_rules! persist_enum {
    ([$($generics:tt)*] $ty:ty {
        $($tag:literal => $variant:ident $(( $($tf:ident : $tt:ty),* $(,)? ))? $({ $($sf:ident : $st:ty),* $(,)? })?),* $(,)?
    }) => {
        impl<$($generics)*> $crate::persist::Persist for $ty {
            fn save(&self, w: &mut $crate::persist::Writer) {
                match self {
                    $(Self::$variant $(( $($tf),* ))? $({ $($sf),* })? => {
                        $crate::persist::Persist::save(&($tag as u8), w);
                        $($( <$tt as $crate::persist::Persist>::save($tf, w); )*)?
                        $($( <$st as $crate::persist::Persist>::save($sf, w); )*)?
                    })*
                }
            }

            fn load(r: &mut $crate::persist::Reader<'_>) -> Result<Self, $crate::persist::PersistError> {
                let tag = <u8 as $crate::persist::Persist>::load(r)?;
                $(if tag == $tag {
                    return Ok(Self::$variant
                        $(( $(<$tt as $crate::persist::Persist>::load(r)?),* ))?
                        $({ $($sf: <$st as $crate::persist::Persist>::load(r)?),* })?);
                })*
                Err(r.error(format!("{tag} is not a tag of {}", stringify!($ty))))
            }

            fn layout(l: &mut $crate::persist::Layout) {
                l.name(stringify!($ty));
                $(
                    l.name(concat!(stringify!($tag), " ", stringify!($variant)));
                    $($( l.name(stringify!($tf)); <$tt as $crate::persist::Persist>::layout(l); )*)?
                    $($( l.name(stringify!($sf)); <$st as $crate::persist::Persist>::layout(l); )*)?
                )*
            }
        }
    };
}
pub(crate) use persist_enum;

macro_rules! persist_number {
    ($($t:ty),*) => {$(
        impl Persist for $t {
            fn save(&self, w: &mut Writer) {
                w.raw(&self.to_le_bytes());
            }

            fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
                Ok(<$t>::from_le_bytes(r.array()?))
            }

            fn layout(l: &mut Layout) {
                l.name(stringify!($t));
            }

            const MIN_SIZE: usize = std::mem::size_of::<$t>();
        }
    )*};
}
// `f64` by `to_le_bytes`: its bits, NaN payloads and the sign of zero included.
persist_number!(u8, u16, u32, u64, i32, i64, f64);

impl Persist for usize {
    fn save(&self, w: &mut Writer) {
        w.u64(*self as u64);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let v = u64::load(r)?;
        usize::try_from(v).map_err(|_| r.error(format!("{v} does not fit a usize")))
    }

    fn layout(l: &mut Layout) {
        l.name("usize");
    }

    const MIN_SIZE: usize = 8;
}

impl Persist for bool {
    fn save(&self, w: &mut Writer) {
        w.raw(&[u8::from(*self)]);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        match u8::load(r)? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(r.error(format!("{b} is not a bool"))),
        }
    }

    fn layout(l: &mut Layout) {
        l.name("bool");
    }
}

impl Persist for char {
    fn save(&self, w: &mut Writer) {
        u32::from(*self).save(w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let v = u32::load(r)?;
        char::from_u32(v).ok_or_else(|| r.error(format!("{v:#x} is not a char")))
    }

    fn layout(l: &mut Layout) {
        l.name("char");
    }

    const MIN_SIZE: usize = 4;
}

/// A string's bytes, after their count: [`String`]'s and `Arc<str>`'s encoding.
fn save_str(s: &str, w: &mut Writer) {
    w.u64(s.len() as u64);
    w.raw(s.as_bytes());
}

impl Persist for String {
    fn save(&self, w: &mut Writer) {
        save_str(self, w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let n = r.len(1)?;
        let bytes = r.raw(n)?;
        String::from_utf8(bytes.to_vec()).map_err(|e| r.error(format!("a string that is not UTF-8: {e}")))
    }

    fn layout(l: &mut Layout) {
        l.name("String");
    }

    const MIN_SIZE: usize = 8;
}

/// A shared string (`observer::SourceId`): the bytes of a [`String`], the same layout.
impl Persist for std::sync::Arc<str> {
    fn save(&self, w: &mut Writer) {
        save_str(self, w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        String::load(r).map(Self::from)
    }

    fn layout(l: &mut Layout) {
        String::layout(l);
    }

    const MIN_SIZE: usize = 8;
}

impl<T: Persist> Persist for Option<T> {
    fn save(&self, w: &mut Writer) {
        match self {
            None => false.save(w),
            Some(v) => {
                true.save(w);
                v.save(w);
            }
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        Ok(if bool::load(r)? { Some(T::load(r)?) } else { None })
    }

    fn layout(l: &mut Layout) {
        l.name("Option");
        T::layout(l);
    }
}

impl<T: Persist> Persist for Vec<T> {
    fn save(&self, w: &mut Writer) {
        w.u64(self.len() as u64);
        for v in self {
            v.save(w);
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let n = r.len(T::MIN_SIZE)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(T::load(r)?);
        }
        Ok(out)
    }

    fn layout(l: &mut Layout) {
        l.name("Vec");
        T::layout(l);
    }

    const MIN_SIZE: usize = 8;
}

impl<T: Persist> Persist for VecDeque<T> {
    fn save(&self, w: &mut Writer) {
        w.u64(self.len() as u64);
        for v in self {
            v.save(w);
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        Vec::load(r).map(VecDeque::from)
    }

    fn layout(l: &mut Layout) {
        l.name("VecDeque");
        T::layout(l);
    }

    const MIN_SIZE: usize = 8;
}

impl<K: Persist + Ord, V: Persist> Persist for BTreeMap<K, V> {
    fn save(&self, w: &mut Writer) {
        w.u64(self.len() as u64);
        for (k, v) in self {
            k.save(w);
            v.save(w);
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let n = r.len(K::MIN_SIZE + V::MIN_SIZE)?;
        let mut out = BTreeMap::new();
        for _ in 0..n {
            let k = K::load(r)?;
            out.insert(k, V::load(r)?);
        }
        Ok(out)
    }

    fn layout(l: &mut Layout) {
        l.name("BTreeMap");
        K::layout(l);
        V::layout(l);
    }

    const MIN_SIZE: usize = 8;
}

impl<T: Persist, const K: usize> Persist for [T; K] {
    fn save(&self, w: &mut Writer) {
        for v in self {
            v.save(w);
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let mut out = Vec::with_capacity(K);
        for _ in 0..K {
            out.push(T::load(r)?);
        }
        out.try_into().map_err(|_| r.error("array length"))
    }

    fn layout(l: &mut Layout) {
        l.name(&format!("[; {K}]"));
        T::layout(l);
    }
}

impl<A: Persist, B: Persist> Persist for (A, B) {
    fn save(&self, w: &mut Writer) {
        self.0.save(w);
        self.1.save(w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let a = A::load(r)?;
        Ok((a, B::load(r)?))
    }

    fn layout(l: &mut Layout) {
        l.name("(,)");
        A::layout(l);
        B::layout(l);
    }
}

impl<T: Persist> Persist for Box<T> {
    fn save(&self, w: &mut Writer) {
        (**self).save(w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        T::load(r).map(Box::new)
    }

    fn layout(l: &mut Layout) {
        T::layout(l);
    }
}

/// A shared value comes back unshared: a snapshot holds values, not who else points at them.
impl<T: Persist> Persist for Arc<T> {
    fn save(&self, w: &mut Writer) {
        (**self).save(w);
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        T::load(r).map(Arc::new)
    }

    fn layout(l: &mut Layout) {
        T::layout(l);
    }
}

impl<T> Persist for std::marker::PhantomData<T> {
    fn save(&self, _w: &mut Writer) {}

    fn load(_r: &mut Reader<'_>) -> Result<Self, PersistError> {
        Ok(Self)
    }

    fn layout(l: &mut Layout) {
        l.name(std::any::type_name::<Self>());
    }

    const MIN_SIZE: usize = 0;
}

/// Column-major `f64`s (vectors too: `SVector` is `SMatrix<f64, R, 1>`).
impl<const R: usize, const C: usize> Persist for SMatrix<f64, R, C> {
    fn save(&self, w: &mut Writer) {
        for v in self.iter() {
            v.save(w);
        }
    }

    fn load(r: &mut Reader<'_>) -> Result<Self, PersistError> {
        let mut out = Self::zeros();
        for v in out.iter_mut() {
            *v = f64::load(r)?;
        }
        Ok(out)
    }

    fn layout(l: &mut Layout) {
        l.name(&format!("SMatrix<f64, {R}, {C}>"));
    }

    const MIN_SIZE: usize = 8 * R * C;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq)]
    struct Inner<const D: usize> {
        v: SMatrix<f64, D, 1>,
        ids: Vec<String>,
        buffer: Vec<f64>,
    }
    persist_struct!([const D: usize] Inner<D> { v, ids } scratch { buffer });

    #[derive(Debug, PartialEq)]
    enum Shape {
        Unit,
        Tuple(f64, Option<u32>),
        Named { a: [bool; 2], b: char },
    }
    persist_enum!([] Shape {
        0 => Unit,
        1 => Tuple(x: f64, y: Option<u32>),
        2 => Named { a: [bool; 2], b: char },
    });

    #[test]
    fn values_come_back_bit_for_bit() {
        let inner = Inner::<3> {
            v: SMatrix::<f64, 3, 1>::new(-0.0, f64::from_bits(0x7ff8_0000_dead_beef), 1e-310),
            ids: vec!["G05".into(), "é".into(), String::new()],
            buffer: vec![1.0],
        };
        let back: Inner<3> = from_bytes(&to_bytes(&inner)).unwrap();
        assert_eq!(back.ids, inner.ids);
        assert!(back.buffer.is_empty(), "scratch comes back empty");
        for (a, b) in back.v.iter().zip(inner.v.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        for shape in [Shape::Unit, Shape::Tuple(2.5, Some(7)), Shape::Named { a: [true, false], b: '→' }] {
            assert_eq!(from_bytes::<Shape>(&to_bytes(&shape)).unwrap(), shape);
        }
        let map: BTreeMap<u16, u64> = [(1004, 3), (1077, 9)].into();
        assert_eq!(from_bytes::<BTreeMap<u16, u64>>(&to_bytes(&map)).unwrap(), map);
    }

    #[test]
    fn corrupt_bytes_are_errors_not_panics_or_huge_allocations() {
        let bytes = to_bytes(&Inner::<2> { v: SMatrix::zeros(), ids: vec!["abc".into()], buffer: vec![] });
        for cut in 0..bytes.len() {
            assert!(from_bytes::<Inner<2>>(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert!(from_bytes::<Inner<2>>(&long).is_err(), "trailing bytes");
        // A length of 2⁶⁴ − 1 strings.
        let mut huge = vec![0u8; 16];
        huge.extend_from_slice(&u64::MAX.to_le_bytes());
        assert!(from_bytes::<Inner<2>>(&huge).is_err());
        assert!(from_bytes::<Shape>(&[9]).is_err());
        assert!(from_bytes::<bool>(&[2]).is_err());
        assert!(from_bytes::<char>(&0xd800u32.to_le_bytes()).is_err());
    }

    #[test]
    fn layouts_differ_when_fields_or_sizes_do() {
        assert_ne!(Layout::of::<Inner<2>>(), Layout::of::<Inner<3>>());
        assert_ne!(Layout::of::<Vec<f64>>(), Layout::of::<Vec<u64>>());
        assert_eq!(Layout::of::<Shape>(), Layout::of::<Shape>());
    }
}
