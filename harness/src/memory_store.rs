//! The robot's memory store: one redb file on the robot that keeps what each node saved
//! of its knowledge (`NodeMemory`: the planner's objects, map and task, perception's
//! instances), with the file layout's version. `cmar deploy robot` serves it on
//! `memory/*`: nodes put their memory there as it changes, and a node that starts asks
//! for its own back, whichever machine it runs on.
//!
//! Every write is one committed transaction, so a store killed mid-write still holds the
//! last complete memory of every node. A file of another layout version is refused
//! whole, naming the version and how to discard it.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{anyhow, bail, Context, Result};
use cmar_msgs::codec::{decode_value, encode_value};
use cmar_msgs::{Keys, Msg, NodeMemory, Stamped};
use cmar_runtime::memory::node_memory;
use cmar_runtime::wire::to_wire;
use redb::{Database, DatabaseError, ReadableDatabase, ReadableTable, TableDefinition};
use tracing::{debug, warn};
use zenoh::{Session, Wait};

/// The layout of the store's file.
pub const STORE_VERSION: u32 = 1;

const META: TableDefinition<&str, u32> = TableDefinition::new("meta");
const MEMORY: TableDefinition<&str, &[u8]> = TableDefinition::new("memory");
const VERSION_KEY: &str = "store_version";

pub struct MemoryStore {
    db: Database,
    path: PathBuf,
}

fn db_err(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("the memory store {}: {e}", path.display())
}

impl MemoryStore {
    /// Opens (or creates) the store at `path`; a store of another layout version is
    /// refused.
    pub fn open(path: &Path) -> Result<Self> {
        let store = Self::open_unchecked(path)?;
        match store.version()? {
            Some(STORE_VERSION) => {}
            Some(v) => bail!(
                "the memory store {} is version {v}; this build reads version {STORE_VERSION}. \
                 Nothing was read. `cmar memory clear` discards it (or run the cmar that wrote it)",
                path.display()
            ),
            None => {
                let txn = store.db.begin_write().map_err(|e| db_err(path, e))?;
                {
                    let mut meta = txn.open_table(META).map_err(|e| db_err(path, e))?;
                    meta.insert(VERSION_KEY, STORE_VERSION)
                        .map_err(|e| db_err(path, e))?;
                    txn.open_table(MEMORY).map_err(|e| db_err(path, e))?;
                }
                txn.commit().map_err(|e| db_err(path, e))?;
            }
        }
        Ok(store)
    }

    fn open_unchecked(path: &Path) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating {} for the memory store", dir.display()))?;
        }
        let db = Database::create(path).map_err(|e| match e {
            DatabaseError::DatabaseAlreadyOpen => anyhow!(
                "the memory store {} is open in another process (a running cmar deploy \
                 robot?); stop it first, or ask it with cmar memory show --config",
                path.display()
            ),
            other => db_err(path, other),
        })?;
        Ok(Self {
            db,
            path: path.to_path_buf(),
        })
    }

    fn version(&self) -> Result<Option<u32>> {
        let txn = self.db.begin_read().map_err(|e| db_err(&self.path, e))?;
        let meta = match txn.open_table(META) {
            Ok(t) => t,
            Err(redb::TableError::TableDoesNotExist(_)) => return Ok(None),
            Err(e) => return Err(db_err(&self.path, e)),
        };
        let v = meta.get(VERSION_KEY).map_err(|e| db_err(&self.path, e))?;
        Ok(v.map(|v| v.value()))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Keeps `memory` as its node's, replacing what was there (one transaction).
    pub fn put(&self, memory: &NodeMemory) -> Result<()> {
        let bytes = encode_value(memory).map_err(|e| db_err(&self.path, e))?;
        let txn = self.db.begin_write().map_err(|e| db_err(&self.path, e))?;
        {
            let mut table = txn.open_table(MEMORY).map_err(|e| db_err(&self.path, e))?;
            table
                .insert(memory.node.as_str(), bytes.as_slice())
                .map_err(|e| db_err(&self.path, e))?;
        }
        txn.commit().map_err(|e| db_err(&self.path, e))
    }

    /// What `node` saved last.
    pub fn get(&self, node: &str) -> Result<Option<NodeMemory>> {
        let txn = self.db.begin_read().map_err(|e| db_err(&self.path, e))?;
        let table = txn.open_table(MEMORY).map_err(|e| db_err(&self.path, e))?;
        let Some(v) = table.get(node).map_err(|e| db_err(&self.path, e))? else {
            return Ok(None);
        };
        let m: NodeMemory = decode_value(v.value())
            .map_err(|e| db_err(&self.path, format!("the memory of {node}: {e}")))?;
        Ok(Some(m))
    }

    /// Every node's memory, by node name.
    pub fn all(&self) -> Result<Vec<NodeMemory>> {
        let txn = self.db.begin_read().map_err(|e| db_err(&self.path, e))?;
        let table = txn.open_table(MEMORY).map_err(|e| db_err(&self.path, e))?;
        let mut out = Vec::new();
        for entry in table.iter().map_err(|e| db_err(&self.path, e))? {
            let (node, v) = entry.map_err(|e| db_err(&self.path, e))?;
            let m: NodeMemory = decode_value(v.value())
                .map_err(|e| db_err(&self.path, format!("the memory of {}: {e}", node.value())))?;
            out.push(m);
        }
        Ok(out)
    }

    /// Forgets `node`'s memory; true if there was one.
    pub fn forget(&self, node: &str) -> Result<bool> {
        let txn = self.db.begin_write().map_err(|e| db_err(&self.path, e))?;
        let had = {
            let mut table = txn.open_table(MEMORY).map_err(|e| db_err(&self.path, e))?;
            let had = table
                .remove(node)
                .map_err(|e| db_err(&self.path, e))?
                .is_some();
            had
        };
        txn.commit().map_err(|e| db_err(&self.path, e))?;
        Ok(had)
    }

    /// Discards the whole store at `path`, whatever its version; refused while a process
    /// has it open. False if there was none.
    pub fn discard(path: &Path) -> Result<bool> {
        if !path.exists() {
            return Ok(false);
        }
        // Opening takes the file's lock: a running deployment keeps it.
        drop(Self::open_unchecked(path)?);
        std::fs::remove_file(path).with_context(|| format!("removing {}", path.display()))?;
        Ok(true)
    }
}

/// The store served on `memory/*` of one robot: held for its lifetime. Dropping it
/// stops serving and waits for the writer to commit what it was given.
pub struct ServedStore {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _queryable: zenoh::query::Queryable<()>,
    to_writer: std::sync::mpsc::Sender<Option<NodeMemory>>,
    writer: Option<std::thread::JoinHandle<()>>,
}

impl Drop for ServedStore {
    fn drop(&mut self) {
        // After everything received so far: the writer commits it, then ends.
        let _ = self.to_writer.send(None);
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

/// Commits the memories it receives, the latest of each node first taken from what is
/// waiting: disk writes (each commit is synced) never run on zenoh's threads, where
/// they would hold up the router's deliveries to this session and so everyone's.
fn write_memories(
    store: Arc<MemoryStore>,
    received: std::sync::mpsc::Receiver<Option<NodeMemory>>,
) {
    let mut open = true;
    while open {
        let Ok(first) = received.recv() else {
            return;
        };
        let mut latest = std::collections::BTreeMap::new();
        for m in std::iter::once(first).chain(received.try_iter()) {
            match m {
                Some(m) => {
                    latest.insert(m.node.clone(), m);
                }
                None => open = false,
            }
        }
        for memory in latest.into_values() {
            match store.put(&memory) {
                Ok(()) => debug!(node = %memory.node, bytes = memory.bytes.len(), "memory kept"),
                Err(e) => warn!("{e:#}"),
            }
        }
    }
}

/// Serves `store` on `session`: every `NodeMemory` put on `memory/<node>` is kept (a
/// payload that does not decode, or that names another node than its key, is dropped
/// and logged), and a query on `memory/<node>` (or `memory/*`) is answered with what
/// is kept, or with version 0 and no bytes when nothing is.
pub fn serve(session: &Session, keys: &Keys, store: Arc<MemoryStore>) -> Result<ServedStore> {
    let all = keys.memory_all();
    let (to_writer, received) = std::sync::mpsc::channel();
    let stop_writer = to_writer.clone();
    let s1 = store.clone();
    let writer = std::thread::Builder::new()
        .name("cmar-memory-store".into())
        .spawn(move || write_memories(s1, received))?;
    let k1 = keys.clone();
    let subscriber = session
        .declare_subscriber(all.clone())
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let memory = match node_memory(&sample) {
                Ok(m) if k1.node_of(key, "memory") == Some(m.node.as_str()) => m,
                Ok(_) => {
                    warn!(
                        key,
                        "memory store: a memory that names another node; dropped"
                    );
                    return;
                }
                Err(e) => {
                    warn!(key, "memory store: dropping payload: {e}");
                    return;
                }
            };
            let _ = to_writer.send(Some(memory));
        })
        .wait()
        .map_err(|e| anyhow!("memory store: subscribing to {all}: {e}"))?;
    let k2 = keys.clone();
    let queryable = session
        .declare_queryable(all.clone())
        .callback(move |query| {
            let asked = query.key_expr().as_str().to_string();
            let wanted = k2.node_of(&asked, "memory").map(str::to_string);
            let memories = match &wanted {
                Some(node) if node != "*" && node != "**" => match store.get(node) {
                    Ok(m) => vec![m.unwrap_or_else(|| NodeMemory {
                        node: node.clone(),
                        version: 0,
                        saved_unix_ms: 0,
                        bytes: Default::default(),
                    })],
                    Err(e) => {
                        let _ = query.reply_err(format!("{e:#}")).wait();
                        return;
                    }
                },
                _ => match store.all() {
                    Ok(all) => all,
                    Err(e) => {
                        let _ = query.reply_err(format!("{e:#}")).wait();
                        return;
                    }
                },
            };
            for m in memories {
                let Ok(key) = k2.memory(&m.node) else {
                    continue;
                };
                let stamped = Stamped {
                    tick: 0,
                    seq: 0,
                    source: "memory".into(),
                    msg: Msg::NodeMemory(m),
                };
                match to_wire(&stamped) {
                    Ok((enc, bytes)) => {
                        let _ = query.reply(key, bytes).encoding(enc).wait();
                    }
                    Err(e) => {
                        let _ = query.reply_err(e.to_string()).wait();
                    }
                }
            }
        })
        .wait()
        .map_err(|e| anyhow!("memory store: serving {all}: {e}"))?;
    Ok(ServedStore {
        _subscriber: subscriber,
        _queryable: queryable,
        to_writer: stop_writer,
        writer: Some(writer),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn memory(node: &str, bytes: &[u8]) -> NodeMemory {
        NodeMemory {
            node: node.into(),
            version: 1,
            saved_unix_ms: 7,
            bytes: bytes.to_vec().into(),
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cmar-store-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir.join("memory.redb")
    }

    #[test]
    fn memories_outlive_the_store_and_replace_each_other() {
        let path = temp("keep");
        {
            let store = MemoryStore::open(&path).unwrap();
            store.put(&memory("reasoning", &[1, 2])).unwrap();
            store.put(&memory("perception", &[3])).unwrap();
            store.put(&memory("reasoning", &[4, 5, 6])).unwrap();
        }
        let store = MemoryStore::open(&path).unwrap();
        assert_eq!(
            store.get("reasoning").unwrap(),
            Some(memory("reasoning", &[4, 5, 6]))
        );
        let names: Vec<_> = store.all().unwrap().into_iter().map(|m| m.node).collect();
        assert_eq!(names, ["perception", "reasoning"]);
        assert!(store.forget("perception").unwrap());
        assert!(!store.forget("perception").unwrap());
        assert_eq!(store.get("perception").unwrap(), None);
        drop(store);
        assert!(MemoryStore::discard(&path).unwrap());
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn a_store_of_another_version_is_refused_whole_until_discarded() {
        let path = temp("version");
        {
            let store = MemoryStore::open(&path).unwrap();
            store.put(&memory("reasoning", &[1])).unwrap();
            let txn = store.db.begin_write().unwrap();
            txn.open_table(META)
                .unwrap()
                .insert(VERSION_KEY, 99)
                .unwrap();
            txn.commit().unwrap();
        }
        let err = MemoryStore::open(&path).err().unwrap().to_string();
        assert!(
            err.contains("is version 99") && err.contains("reads version 1"),
            "{err}"
        );
        assert!(err.contains("cmar memory clear"), "{err}");
        assert!(MemoryStore::discard(&path).unwrap());
        let store = MemoryStore::open(&path).unwrap();
        assert!(store.all().unwrap().is_empty());
        drop(store);
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn an_open_store_cannot_be_opened_or_discarded_twice() {
        let path = temp("lock");
        let store = MemoryStore::open(&path).unwrap();
        let err = MemoryStore::open(&path).err().unwrap().to_string();
        assert!(err.contains("open in another process"), "{err}");
        assert!(MemoryStore::discard(&path).is_err());
        drop(store);
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }
}
