//! MPI helpers: agreeing on errors across ranks, reductions, and the panic
//! hook that ends every rank.
//!
//! Every stage that can fail on some ranks only (bad data, I/O) ends with
//! [`Ctx::agree`]: a collective that tells all ranks whether any rank failed
//! and carries the first failing rank's message, so all ranks stop together
//! with one message and nobody waits in a collective that never comes.
use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

use crate::Error;

pub struct Ctx {
    pub world: SimpleCommunicator,
    pub rank: usize,
    pub size: usize,
}

impl Ctx {
    pub fn new(world: SimpleCommunicator) -> Ctx {
        let rank = world.rank() as usize;
        let size = world.size() as usize;
        Ctx { world, rank, size }
    }

    /// Collective: Ok on every rank if Ok on all, else `Error::Agreed` with the
    /// lowest failing rank's message on every rank.
    pub fn agree<T>(&self, r: Result<T, Error>) -> Result<T, Error> {
        let mine = if r.is_err() { self.rank as i32 } else { self.size as i32 };
        let mut first = 0i32;
        self.world.all_reduce_into(&mine, &mut first, SystemOperation::min());
        if first as usize == self.size {
            return r;
        }
        // the failing rank's kind and message, as "kind\0message"
        let mut msg: Vec<u8> = match &r {
            Err(e) if first as usize == self.rank => format!("{}\0{e}", e.kind()).into_bytes(),
            _ => Vec::new(),
        };
        let root = self.world.process_at_rank(first);
        let mut len = msg.len() as u64;
        root.broadcast_into(&mut len);
        msg.resize(len as usize, 0);
        root.broadcast_into(&mut msg[..]);
        let text = String::from_utf8_lossy(&msg);
        let (kind, message) = text.split_once('\0').unwrap_or(("", &text));
        Err(Error::Agreed { rank: first as usize, kind: kind.to_string(), message: message.to_string() })
    }

    pub fn max(&self, x: f64) -> f64 {
        let mut y = 0.0;
        self.world.all_reduce_into(&x, &mut y, SystemOperation::max());
        y
    }

    pub fn sum(&self, x: f64) -> f64 {
        let mut y = 0.0;
        self.world.all_reduce_into(&x, &mut y, SystemOperation::sum());
        y
    }

    /// The element-wise sum over the ranks, on every rank.
    pub fn sum_vec(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        self.world.all_reduce_into(x, &mut y[..], SystemOperation::sum());
        y
    }

    /// Values of every rank, on every rank.
    pub fn all_gather(&self, x: f64) -> Vec<f64> {
        let mut v = vec![0.0; self.size];
        self.world.all_gather_into(&x, &mut v[..]);
        v
    }

    /// Sends `to[q]` to rank q (collective, MPI_Alltoallv) and returns what
    /// every rank sent to this one, in rank order.
    pub fn exchange(&self, to: &[Vec<f64>]) -> Vec<f64> {
        assert_eq!(to.len(), self.size, "one buffer per rank");
        let counts: Vec<i32> = to.iter().map(|b| i32::try_from(b.len()).expect("an exchange of under 2^31 values")).collect();
        let mut from_counts = vec![0i32; self.size];
        self.world.all_to_all_into(&counts[..], &mut from_counts[..]);
        let send: Vec<f64> = to.concat();
        let mut recv = vec![0.0; from_counts.iter().map(|&n| n as usize).sum()];
        let (sd, rd) = (displs(&counts), displs(&from_counts));
        let out = Partition::new(&send[..], &counts[..], &sd[..]);
        let mut into = PartitionMut::new(&mut recv[..], &from_counts[..], &rd[..]);
        self.world.all_to_all_varcount_into(&out, &mut into);
        recv
    }

    /// Rank 0's `v` on every rank (collective): the others' `v` is
    /// replaced, its length and contents.
    pub fn broadcast_vec<T: Equivalence + Clone + Default>(&self, v: &mut Vec<T>) {
        let mut len = v.len() as u64;
        self.world.process_at_rank(0).broadcast_into(&mut len);
        if self.rank != 0 {
            v.clear();
            v.resize(len as usize, T::default());
        }
        self.broadcast_slice(v);
    }

    /// Rank 0's `v` on every rank, whose `v` has its length (collective).
    pub fn broadcast_slice<T: Equivalence>(&self, v: &mut [T]) {
        // (MPI counts are i32: 2^30 values or more go in pieces)
        for piece in v.chunks_mut(1 << 30) {
            self.world.process_at_rank(0).broadcast_into(piece);
        }
    }

    /// Rank 0's strings on every rank (collective).
    pub fn broadcast_strings(&self, v: &mut Vec<String>) {
        let mut bytes = if self.rank == 0 { v.join("\0").into_bytes() } else { Vec::new() };
        let mut n = v.len() as u64;
        self.world.process_at_rank(0).broadcast_into(&mut n);
        self.broadcast_vec(&mut bytes);
        if self.rank != 0 {
            let text = String::from_utf8(bytes).expect("rank 0 sent UTF-8");
            *v = if n == 0 { Vec::new() } else { text.split('\0').map(str::to_string).collect() };
            assert_eq!(v.len() as u64, n, "rank 0's strings hold no NUL");
        }
    }

    /// Sends `v` to rank `to`, whose [`Ctx::receive_vec`] takes it: its
    /// length, then the values in pieces of at most 2³⁰ (MPI counts are i32).
    pub fn send_vec<T: Equivalence>(&self, to: usize, v: &[T]) {
        let to = self.world.process_at_rank(to as i32);
        to.send(&(v.len() as u64));
        v.chunks(1 << 30).for_each(|piece| to.send(piece));
    }

    /// The next vector rank `from` sends this rank ([`Ctx::send_vec`]).
    pub fn receive_vec<T: Equivalence + Clone + Default>(&self, from: usize) -> Vec<T> {
        let from = self.world.process_at_rank(from as i32);
        let (len, _) = from.receive::<u64>();
        let mut v = vec![T::default(); len as usize];
        v.chunks_mut(1 << 30).for_each(|piece| {
            from.receive_into(piece);
        });
        v
    }

    /// Every rank's `x`, joined in rank order, on every rank (collective,
    /// MPI_Allgatherv).
    pub fn all_gather_vec(&self, x: &[f64]) -> Vec<f64> {
        let count = i32::try_from(x.len()).expect("a gather of under 2^31 values per rank");
        let mut counts = vec![0i32; self.size];
        self.world.all_gather_into(&count, &mut counts[..]);
        let mut all = vec![0.0; counts.iter().map(|&n| n as usize).sum()];
        let at = displs(&counts);
        let mut into = PartitionMut::new(&mut all[..], &counts[..], &at[..]);
        self.world.all_gather_varcount_into(x, &mut into);
        all
    }

    /// The element-wise max over the ranks, on every rank.
    pub fn max_vec(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        self.world.all_reduce_into(x, &mut y[..], SystemOperation::max());
        y
    }

    /// The ranks that share this rank's node (and its memory).
    pub fn ranks_on_node(&self) -> usize {
        self.world.split_shared(self.rank as i32).size() as usize
    }

    pub fn barrier(&self) {
        self.world.barrier();
    }
}

/// A panic on any rank prints its message and aborts the whole MPI job.
/// Each block's offset, for blocks of `counts` values in turn (MPI's displacements).
fn displs(counts: &[i32]) -> Vec<i32> {
    counts.iter().scan(0, |acc, &n| Some(std::mem::replace(acc, *acc + n))).collect()
}

pub fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default(info);
        eprintln!("femfree: internal error (a bug): aborting all ranks");
        mpi::topology::SimpleCommunicator::world().abort(70);
    }));
}

/// Fault injection for the tests of failure handling, built only with the
/// test-only feature `fault-injection`: with `FEMFREE_FAULT=panic|error`,
/// `FEMFREE_FAULT_RANK=r`, optionally `FEMFREE_FAULT_AT=solve|write`
/// (default solve) and `FEMFREE_FAULT_SKIP=k` (the first k times pass), rank r panics or fails alone at that point (just before
/// the solve, or after `fields.h5` is written), while the other ranks go on
/// into PETSc's collectives. Every rank must still end, with the message,
/// and leave no output.
#[cfg(feature = "fault-injection")]
pub fn injected_fault(rank: usize, at: &str) -> Result<(), Error> {
    let (Ok(kind), Ok(r)) = (std::env::var("FEMFREE_FAULT"), std::env::var("FEMFREE_FAULT_RANK")) else {
        return Ok(());
    };
    if r.parse::<usize>().ok() != Some(rank) || std::env::var("FEMFREE_FAULT_AT").unwrap_or_else(|_| "solve".into()) != at {
        return Ok(());
    }
    // FEMFREE_FAULT_SKIP=k: the first k times pass (a study's k-th run fails)
    static SEEN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let skip: usize = std::env::var("FEMFREE_FAULT_SKIP").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    if SEEN.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < skip {
        return Ok(());
    }
    match kind.as_str() {
        "panic" => panic!("injected fault (FEMFREE_FAULT=panic) on rank {rank}"),
        _ => Err(Error::Injected(format!("injected fault (FEMFREE_FAULT={kind}) on rank {rank}"))),
    }
}

/// Without the test-only feature `fault-injection`: nothing.
#[cfg(not(feature = "fault-injection"))]
#[inline(always)]
pub fn injected_fault(_rank: usize, _at: &str) -> Result<(), Error> {
    Ok(())
}

/// A `/proc/self/status` figure in bytes (given in kB), 0 if unknown.
fn status_bytes(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with(key)).and_then(|l| l.split_whitespace().nth(1).and_then(|k| k.parse::<f64>().ok())))
        .map(|kb| kb * 1024.0)
        .unwrap_or(0.0)
}

/// Peak resident memory of this process in bytes (VmHWM), 0 if unknown.
pub fn peak_rss_bytes() -> f64 {
    status_bytes("VmHWM:")
}

/// Resident memory of this process now, in bytes (VmRSS), 0 if unknown.
pub fn rss_bytes() -> f64 {
    status_bytes("VmRSS:")
}

/// File descriptors this process holds open now.
pub fn open_files() -> usize {
    std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count())
}
