//! A small set of module ids that keeps its memory.

/// A few module ids, kept in a vector that is cleared, not freed, every tick (a `BTreeSet`
/// allocated a node at the first insert of every tick).
#[derive(Debug, Default)]
pub(super) struct IdSet(Vec<u16>);

impl IdSet {
    pub(super) fn insert(&mut self, id: u16) {
        if !self.0.contains(&id) {
            self.0.push(id);
        }
    }
    pub(super) fn contains(&self, id: &u16) -> bool {
        self.0.contains(id)
    }
    pub(super) fn clear(&mut self) {
        self.0.clear();
    }
    pub(super) fn iter(&self) -> std::slice::Iter<'_, u16> {
        self.0.iter()
    }
    pub(super) fn extend(&mut self, ids: impl IntoIterator<Item = u16>) {
        for id in ids {
            self.insert(id);
        }
    }
}
