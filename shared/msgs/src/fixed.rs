use crate::ZeroCopySend;

/// A UTF-8 string of at most `N` bytes in a fixed-layout field.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct FixedStr<const N: usize> {
    len: u16,
    bytes: [u8; N],
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FixedStrError {
    #[error("text of {got} bytes exceeds the capacity of {capacity} bytes: {text:?}")]
    TooLong {
        got: usize,
        capacity: usize,
        text: String,
    },
}

impl<const N: usize> FixedStr<N> {
    pub const CAPACITY: usize = N;

    pub const fn empty() -> Self {
        Self {
            len: 0,
            bytes: [0; N],
        }
    }

    pub fn new(s: &str) -> Result<Self, FixedStrError> {
        if s.len() > N {
            return Err(FixedStrError::TooLong {
                got: s.len(),
                capacity: N,
                text: s.to_owned(),
            });
        }
        let mut v = Self::empty();
        v.bytes[..s.len()].copy_from_slice(s.as_bytes());
        v.len = s.len() as u16;
        Ok(v)
    }

    /// For free text such as an error message, where keeping the beginning beats refusing it:
    /// cuts at a character boundary and ends with "…" so the cut is visible.
    pub fn new_marked(s: &str) -> Self {
        if let Ok(v) = Self::new(s) {
            return v;
        }
        const MARK: &str = "…";
        let mut end = N.saturating_sub(MARK.len());
        while end > 0 && !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut out = String::with_capacity(N);
        out.push_str(&s[..end]);
        if out.len() + MARK.len() <= N {
            out.push_str(MARK);
        }
        Self::new(&out).unwrap_or_else(|_| Self::empty())
    }

    /// The text; a corrupted length or invalid UTF-8 (from a foreign writer) reads as the valid prefix.
    pub fn as_str(&self) -> &str {
        let n = (self.len as usize).min(N);
        match core::str::from_utf8(&self.bytes[..n]) {
            Ok(s) => s,
            Err(e) => core::str::from_utf8(&self.bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }
}

impl<const N: usize> Default for FixedStr<N> {
    fn default() -> Self {
        Self::empty()
    }
}

impl<const N: usize> core::fmt::Debug for FixedStr<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl<const N: usize> core::fmt::Display for FixedStr<N> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}
