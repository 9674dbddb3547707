//! The effects a run simulated: each term registers itself when it is
//! assembled or evaluated, so `summary.json`'s `effects` lists what ran, not
//! what the scene seemed to ask for.

/// The names of the terms that ran, in the order they first ran.
#[derive(Clone, Debug, Default)]
pub struct Effects(Vec<&'static str>);

impl Effects {
    /// Registers a term (once). Call it on every rank alike: for a term of the
    /// system, not for a rank's share of it.
    pub fn add(&mut self, name: &'static str) {
        if !self.0.contains(&name) {
            self.0.push(name);
        }
    }
    pub fn names(&self) -> Vec<String> {
        self.0.iter().map(|s| s.to_string()).collect()
    }
}
