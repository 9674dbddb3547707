//! What one rank keeps of a numbered whole (the mesh's nodes and cells,
//! the cloud's particles): the natural id of each kept item, in order, and
//! each natural id's place among them.

/// The kept items of a whole of [`Kept::total`] items, by natural id.
#[derive(Clone, Debug)]
pub struct Kept {
    /// The natural id of each kept item, increasing.
    ids: Vec<u32>,
    /// Each natural id's place among the kept ones (`u32::MAX`: not kept).
    local_of: Vec<u32>,
}

impl Kept {
    /// The items `marks` marks, of a whole of `marks.len()`.
    pub fn of_marks(marks: &[bool]) -> Kept {
        Kept::of_ids((0..marks.len() as u32).filter(|&i| marks[i as usize]).collect(), marks.len())
    }

    /// The items `ids` (increasing) of a whole of `total`.
    pub fn of_ids(ids: Vec<u32>, total: usize) -> Kept {
        let mut local_of = vec![u32::MAX; total];
        ids.iter().enumerate().for_each(|(l, &i)| local_of[i as usize] = l as u32);
        Kept { ids, local_of }
    }

    /// The items of the whole.
    pub fn total(&self) -> usize {
        self.local_of.len()
    }

    /// The natural ids kept, in order.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The place of natural id i among the kept ones, if it is kept.
    #[inline]
    pub fn local(&self, i: usize) -> Option<usize> {
        match self.local_of[i] {
            u32::MAX => None,
            l => Some(l as usize),
        }
    }

    /// The natural id of the kept item at place l.
    #[inline]
    pub fn natural(&self, l: usize) -> usize {
        self.ids[l] as usize
    }
}
