//! Just enough of the flatbuffers wire format to read AEDAT 4 tables, every access bounds-checked
//! (a corrupt buffer gives an error, never a panic or an out-of-range read).

/// Why a buffer could not be read: a short description for the caller's error.
pub(crate) type Invalid = String;

fn u16_at(buf: &[u8], pos: usize) -> Result<u16, Invalid> {
    buf.get(pos..pos + 2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .ok_or_else(|| format!("offset {pos} is past the buffer"))
}

pub(crate) fn u32_at(buf: &[u8], pos: usize) -> Result<u32, Invalid> {
    buf.get(pos..pos.saturating_add(4))
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .ok_or_else(|| format!("offset {pos} is past the buffer ({} bytes)", buf.len()))
}

fn i32_at(buf: &[u8], pos: usize) -> Result<i32, Invalid> {
    u32_at(buf, pos).map(|v| v as i32)
}

pub(crate) fn i64_at(buf: &[u8], pos: usize) -> Result<i64, Invalid> {
    buf.get(pos..pos.saturating_add(8))
        .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
        .ok_or_else(|| format!("offset {pos} is past the buffer ({} bytes)", buf.len()))
}

/// A table of a flatbuffer: its position and its vtable's.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Table {
    pos: usize,
    vtable: usize,
    vtable_len: usize,
}

impl Table {
    /// The root table of `buf` (a u32 offset at its start).
    pub fn root(buf: &[u8]) -> Result<Table, Invalid> {
        Table::at(buf, u32_at(buf, 0)? as usize)
    }

    fn at(buf: &[u8], pos: usize) -> Result<Table, Invalid> {
        let soffset = i32_at(buf, pos)? as i64;
        let vtable = pos as i64 - soffset;
        if vtable < 0 || vtable as usize >= buf.len() {
            return Err(format!("table at {pos} has its vtable outside the buffer"));
        }
        let vtable = vtable as usize;
        let vtable_len = u16_at(buf, vtable)? as usize;
        if vtable_len < 4 || vtable + vtable_len > buf.len() {
            return Err(format!("vtable at {vtable} has a bad size {vtable_len}"));
        }
        Ok(Table { pos, vtable, vtable_len })
    }

    /// Position of field `id`, or None when absent (default value).
    fn field(&self, buf: &[u8], id: usize) -> Result<Option<usize>, Invalid> {
        let slot = 4 + 2 * id;
        if slot + 2 > self.vtable_len {
            return Ok(None);
        }
        let off = u16_at(buf, self.vtable + slot)? as usize;
        Ok((off != 0).then_some(self.pos + off))
    }

    pub fn i32_field(&self, buf: &[u8], id: usize, default: i32) -> Result<i32, Invalid> {
        self.field(buf, id)?.map_or(Ok(default), |p| i32_at(buf, p))
    }

    pub fn i64_field(&self, buf: &[u8], id: usize, default: i64) -> Result<i64, Invalid> {
        self.field(buf, id)?.map_or(Ok(default), |p| i64_at(buf, p))
    }

    /// A vector field: (position of the first element, number of elements), checked to fit
    /// `elem_size`-byte elements in the buffer; None when absent.
    pub fn vector_field(
        &self,
        buf: &[u8],
        id: usize,
        elem_size: usize,
    ) -> Result<Option<(usize, usize)>, Invalid> {
        let Some(p) = self.field(buf, id)? else { return Ok(None) };
        let start = p + u32_at(buf, p)? as usize;
        let len = u32_at(buf, start)? as usize;
        let first = start + 4;
        if len.checked_mul(elem_size).and_then(|b| b.checked_add(first)).is_none_or(|end| end > buf.len()) {
            return Err(format!(
                "a vector of {len} elements at {start} runs past the buffer ({} bytes)",
                buf.len()
            ));
        }
        Ok(Some((first, len)))
    }

    /// A string field (UTF-8, lossy), or None when absent.
    pub fn string_field(&self, buf: &[u8], id: usize) -> Result<Option<String>, Invalid> {
        Ok(self
            .vector_field(buf, id, 1)?
            .map(|(first, len)| String::from_utf8_lossy(&buf[first..first + len]).into_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrupt_buffers_are_errors() {
        assert!(Table::root(&[]).is_err());
        assert!(Table::root(&[200, 0, 0, 0]).is_err());
        // root at 4, vtable soffset pointing before the start
        assert!(Table::root(&[4, 0, 0, 0, 100, 0, 0, 0]).is_err());
    }
}
