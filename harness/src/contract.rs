//! `cmar contract`: the contract document, `docs/CONTRACT.md`, generated from the code so
//! that it cannot drift from it. Every key under `cmar/<robot>/` with its schema and
//! encoding strings, and who publishes, subscribes, answers or asks on it (from the node
//! specs of the deployment graph, with the headless sim and the hardware bridge as its
//! two bridges); the tick, liveliness, memory and LLM keys; and every schema's fields in
//! their wire order, as serde lays them out (`serde-reflection`, traced by deserializing
//! every body type). The same registry goes to
//! `python/cmar/contract_registry.json`, from which the Python package's codec reads and
//! writes every schema (and any other language's generator can).
//! `cmar contract --check` fails when a committed file is not what the code says.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{anyhow, bail, Context, Result};
use cmar_fetch_ros1::FetchRos1Node;
use cmar_msgs::keys::CONTRACT_VERSION;
use cmar_msgs::{Format as WireFormat, Keys, Schema, WireEncoding};
use cmar_node::NodeSpec;
use serde_reflection::{ContainerFormat, Format, Named, Registry, Samples, Tracer, TracerConfig};

mod units;

#[derive(clap::Args, Debug)]
pub struct ContractArgs {
    /// Where the document goes.
    #[arg(long, default_value = "docs/CONTRACT.md")]
    pub out: PathBuf,
    /// Where the schema registry goes: every type's serde layout as JSON
    /// (`serde-reflection`'s format), for generators of other languages' codecs.
    #[arg(long, default_value = "python/cmar/contract_registry.json")]
    pub registry: PathBuf,
    /// Algorithm parameters (TOML): the graph the specs come from.
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Write nothing; fail when `--out` differs from what the code says.
    #[arg(long)]
    pub check: bool,
}

pub fn run(args: &ContractArgs) -> Result<()> {
    let params = crate::net::load_params(&args.params)?;
    for (path, text) in [
        (&args.out, render(&params)?),
        (&args.registry, registry_json()?),
    ] {
        if args.check {
            let committed = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            if committed != text {
                bail!(
                    "{} is stale: it is not what the code says; run `cmar contract` and \
                     commit it",
                    path.display()
                );
            }
            println!("{} is current", path.display());
        } else {
            std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
            println!("wrote {} ({} bytes)", path.display(), text.len());
        }
    }
    Ok(())
}

/// The schema registry as pretty JSON: the keys under `cmar/<robot>/` with their schemas
/// (a per-node key with `<node>` in it), the body type of each schema, and every type's
/// container format.
pub fn registry_json() -> Result<String> {
    let bodies: BTreeMap<String, &str> = Schema::ALL
        .iter()
        .map(|&s| (s.to_string(), body_type(s)))
        .collect();
    let keys = Keys::new("ROBOT")?;
    let generic = |key: String| key.replacen("cmar/ROBOT/", "", 1).replace("NODE", "<node>");
    let mut topics: BTreeMap<String, String> = keys
        .topics()
        .into_iter()
        .map(|(k, s)| (generic(k), s.to_string()))
        .collect();
    for (key, schema) in [
        (keys.tick("NODE")?, Schema::TickDone),
        (keys.memory("NODE")?, Schema::NodeMemory),
        (keys.diag("NODE")?, Schema::Blob),
    ] {
        topics.insert(generic(key), schema.to_string());
    }
    let queries: BTreeMap<String, [Option<String>; 2]> =
        [keys.path(), keys.sim_control(), keys.ground_truth()]
            .into_iter()
            .map(|k| {
                let [q, r] = query_schemas(&keys, &k);
                (
                    generic(k),
                    [q.map(|s| s.to_string()), r.map(|s| s.to_string())],
                )
            })
            .collect();
    let doc = serde_json::json!({
        "contract_version": CONTRACT_VERSION,
        "keys": topics,
        "queries": queries,
        "liveliness": generic(keys.alive("NODE")?),
        "schemas": bodies,
        "types": trace_schemas()?,
        "units": units::UNITS
            .iter()
            .map(|(t, f, u)| (format!("{t}.{f}"), *u))
            .collect::<BTreeMap<_, _>>(),
    });
    Ok(serde_json::to_string_pretty(&doc)? + "\n")
}

/// The document for the robot of `params`, its id written `<robot>`.
pub fn render(params: &cmar_node::Params) -> Result<String> {
    let keys = Keys::new(&params.robot.id)?;
    let mut specs: Vec<NodeSpec> = crate::graphs::robot_nodes(&keys, params, None, "cmar", None)?
        .iter()
        .map(|n| n.spec())
        .collect();
    specs.push(FetchRos1Node::spec_for(&keys));
    let registry = trace_schemas()?;
    let generic = |key: &str| key.replacen(keys.root(), "cmar/<robot>", 1);

    let mut out = String::new();
    let w = &mut out;
    writeln!(w, "# The cmar contract (version {CONTRACT_VERSION})")?;
    writeln!(w)?;
    writeln!(
        w,
        "Generated by `cmar contract` from the Rust types and node specs; do not edit. \
         CI fails when this file is not what the code says (`cmar contract --check`)."
    )?;
    writeln!(w)?;
    writeln!(w, "## Payloads")?;
    writeln!(w)?;
    writeln!(
        w,
        "Every payload is one message in an envelope: `tick` (u64, the tick of the input \
         that caused it), `seq` (u64, the publisher's count on that key), `source` (str, \
         the publishing node), then the body. The zenoh encoding string names the format \
         and the schema with its version, e.g. `{}` or `{}`. Bincode is little-endian \
         with fixed-width integers: a `str`, `bytes` or sequence is a u64 length and its \
         elements, an option a u8 (0 or 1) and the value, an enum a u32 variant index and \
         the variant's fields. JSON carries the same fields by name. A payload of another \
         schema or version than the key's, or one that breaks its schema's invariants \
         (sizes, finite numbers, limits), is dropped and counted by the receiver.",
        WireEncoding::new(WireFormat::Bincode, Schema::Odometry),
        WireEncoding::new(WireFormat::Json, Schema::Odometry)
    )?;
    writeln!(w)?;
    writeln!(w, "## Keys")?;
    writeln!(w)?;
    writeln!(
        w,
        "`<robot>` is the robot's id (`robot.id`, `{}` by default). Publishers and \
         subscribers are the nodes of the deployment graph (the bridge is `sim`, the \
         headless simulator, or `{}`, the hardware bridge); a node of your own joins \
         any row.",
        params.robot.id,
        FetchRos1Node::spec_for(&keys).name
    )?;
    writeln!(w)?;
    writeln!(w, "| key | schema | published by | subscribed by |")?;
    writeln!(w, "|---|---|---|---|")?;
    for (key, schema) in keys.topics() {
        let publishers = names(&specs, |s| s.publishes.iter().any(|p| p == &key));
        let subscribers = names(&specs, |s| s.subscribes.iter().any(|p| matches(p, &key)));
        let answered = names(&specs, |s| s.queryables.iter().any(|p| p == &key));
        let asked = names(&specs, |s| s.queries.iter().any(|p| p == &key));
        let (by, of) = if answered == NOBODY {
            (publishers, subscribers)
        } else {
            (
                format!("answered by {answered}"),
                format!("asked by {asked}"),
            )
        };
        writeln!(
            w,
            "| `{}` | [{schema}](#{}) | {by} | {of} |",
            generic(&key),
            anchor(&schema.to_string())
        )?;
    }
    writeln!(
        w,
        "Outside the graph: a detector node (`examples/detector/detector.py`, or your own \
         model) publishes `sensors/head_camera/detections` on the robot; `cmar sim-ros`, the \
         ROS emulator, publishes `sim/head_camera/detections` (its ground truth) for the \
         example detector to relay; `cmar task` publishes `task/request` and `cmar estop` \
         `safety/estop`."
    )?;
    writeln!(w)?;
    writeln!(w, "Queries (a request, then one reply):")?;
    writeln!(w)?;
    writeln!(w, "| key | request → reply | answered by | asked by |")?;
    writeln!(w, "|---|---|---|---|")?;
    let mut queried: Vec<&String> = specs.iter().flat_map(|s| &s.queryables).collect();
    queried.sort();
    queried.dedup();
    for key in queried {
        let [request, reply] = query_schemas(&keys, key);
        let link = |s: Option<Schema>| {
            s.map_or("nothing".to_string(), |s| {
                format!("[{s}](#{})", anchor(&s.to_string()))
            })
        };
        writeln!(
            w,
            "| `{}` | {} → {} | {} | {} |",
            generic(key),
            link(request),
            link(reply),
            names(&specs, |s| s.queryables.contains(key)),
            names(&specs, |s| s.queries.contains(key))
        )?;
    }
    writeln!(w)?;
    // A placeholder id, written `<node>`.
    let node = "NODE";
    let generic = |key: &str| generic(key).replace(node, "<node>");
    writeln!(w, "Per node:")?;
    writeln!(w)?;
    writeln!(w, "| key | schema | what |")?;
    writeln!(w, "|---|---|---|")?;
    for (key, schema, what) in [
        (
            keys.tick(node).unwrap_or_default(),
            Some(Schema::TickDone),
            "the node's tick marker: after a tick's outputs, how many it put on each key",
        ),
        (
            keys.alive(node).unwrap_or_default(),
            None,
            "a liveliness token, held while the node's session is up",
        ),
        (
            keys.memory(node).unwrap_or_default(),
            Some(Schema::NodeMemory),
            "what the node learnt, saved to and restored from the robot's memory store",
        ),
        (
            keys.diag(node).unwrap_or_default(),
            Some(Schema::Blob),
            "diagnostics (`cmar bench transport`, `cmar up --graph diag`)",
        ),
    ] {
        let schema = schema.map_or("liveliness (no payload)".to_string(), |s| {
            format!("[{s}](#{})", anchor(&s.to_string()))
        });
        writeln!(w, "| `{}` | {schema} | {what} |", generic(&key))?;
    }
    // The LLM keys of a gateway, its name written `<name>`.
    let llm = |key: Result<String, _>| key.unwrap_or_default().replace("NAME", "<name>");
    writeln!(
        w,
        "| `{}` | chat-completions JSON | an LLM gateway's queryable (`cmar peer llm-gateway`) |",
        llm(cmar_msgs::keys::llm_chat("NAME"))
    )?;
    writeln!(
        w,
        "| `{}` | liveliness (no payload) | held while that gateway is up |",
        llm(cmar_msgs::keys::llm_alive("NAME"))
    )?;
    writeln!(w)?;
    writeln!(w, "## Ticks")?;
    writeln!(w)?;
    writeln!(
        w,
        "Under the simulated clock a node runs tick t once every upstream's marker for \
         tick t (t - 1 on a feedback edge) has arrived with as many messages as it \
         announced: the bridge owns the clock and the run is reproducible. By the wall \
         clock (hardware) a node ticks when any input arrives and markers are not waited \
         for. A node starts ticking once its consumers' liveliness tokens are present."
    )?;
    writeln!(w)?;
    writeln!(w, "## Schemas")?;
    writeln!(w)?;
    for schema in Schema::ALL {
        let body = body_type(schema);
        writeln!(w, "### {schema}")?;
        writeln!(w)?;
        writeln!(
            w,
            "`{}` · `{}` · body `{body}`",
            WireEncoding::new(WireFormat::Bincode, schema),
            WireEncoding::new(WireFormat::Json, schema)
        )?;
        writeln!(w)?;
        container(w, &registry, body)?;
    }
    writeln!(w, "## Types")?;
    writeln!(w)?;
    let bodies: Vec<&str> = Schema::ALL.iter().map(|&s| body_type(s)).collect();
    for name in registry.keys().filter(|n| !bodies.contains(&n.as_str())) {
        writeln!(w, "### {name}")?;
        writeln!(w)?;
        container(w, &registry, name)?;
    }
    Ok(out)
}

const NOBODY: &str = "—";

/// The nodes whose spec satisfies `f`, comma-separated, or a dash.
fn names(specs: &[NodeSpec], f: impl Fn(&NodeSpec) -> bool) -> String {
    let found: Vec<String> = specs
        .iter()
        .filter(|s| f(s))
        .map(|s| s.name.clone())
        .collect();
    if found.is_empty() {
        NOBODY.into()
    } else {
        found.join(", ")
    }
}

/// Whether key-expression `expr` (chunks, `*` for one, `**` for any number) covers `key`.
fn matches(expr: &str, key: &str) -> bool {
    fn go(e: &[&str], k: &[&str]) -> bool {
        match (e.first(), k.first()) {
            (Some(&"**"), _) => (0..=k.len()).any(|i| go(&e[1..], &k[i..])),
            (Some(&"*"), Some(_)) => go(&e[1..], &k[1..]),
            (Some(a), Some(b)) => a == b && go(&e[1..], &k[1..]),
            (None, None) => true,
            _ => false,
        }
    }
    let e: Vec<&str> = expr.split('/').collect();
    let k: Vec<&str> = key.split('/').collect();
    go(&e, &k)
}

/// The schemas of a queryable's request (None: none) and reply.
fn query_schemas(keys: &Keys, key: &str) -> [Option<Schema>; 2] {
    if key == keys.path() {
        [Some(Schema::PathRequest), Some(Schema::PathReply)]
    } else if key == keys.sim_control() {
        [Some(Schema::SimControl), Some(Schema::SimReply)]
    } else if key == keys.ground_truth() {
        [None, Some(Schema::GroundTruth)]
    } else {
        [None, None]
    }
}

/// The markdown anchor of a heading.
fn anchor(heading: &str) -> String {
    heading
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == ' ' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The Rust type that carries `schema`'s body.
fn body_type(schema: Schema) -> &'static str {
    match schema {
        Schema::SceneGraph => "SceneGraphMsg",
        s => s.name().trim_start_matches("cmar."),
    }
}

/// A registry of every type the schemas' bodies hold, traced by deserializing them.
fn trace_schemas() -> Result<Registry> {
    let mut tracer = Tracer::new(TracerConfig::default());
    let seen = Samples::new();
    // Deserializing a type explores every variant of its own, but not of the enums
    // inside it: those come first, by name (`registry()` names any that are missing).
    macro_rules! every_variant {
        ($($t:ty),* $(,)?) => {$(
            tracer
                .trace_type::<$t>(&seen)
                .map_err(|e| anyhow!("tracing {}: {e}", stringify!($t)))?;
        )*};
    }
    use cmar_msgs::types::*;
    every_variant!(
        // Enums inside the bodies.
        ArticulateAction,
        GoalKind,
        GoalState,
        PathGoal,
        TargetSpec,
        TaskKind,
        TaskState,
        FrontierKind,
        Relation,
        // The bodies.
        CameraFrame,
        Odometry,
        ContainerView,
        ObjectObservations,
        BevMap,
        MapTopology,
        PathRequest,
        PathReply,
        PlanDecision,
        SceneGraphMsg,
        ActuationGoal,
        CmdVel,
        Articulate,
        ActuationStatus,
        TaskRequest,
        TaskStatus,
        SimControl,
        SimReply,
        GroundTruth,
        Blob,
        TickDone,
        Safety,
        Detections,
        HeadCommand,
        JointState,
        NodeMemory,
    );
    tracer
        .registry()
        .map_err(|e| anyhow!("the schemas' registry is incomplete: {e}"))
}

/// One container of the registry: its fields (or variants) in wire order.
fn container(w: &mut String, registry: &Registry, name: &str) -> Result<()> {
    let Some(format) = registry.get(name) else {
        bail!("{name} was not traced");
    };
    let fields = |w: &mut String, fields: &[Named<Format>]| -> std::fmt::Result {
        writeln!(w, "| field | type | unit, frame |")?;
        writeln!(w, "|---|---|---|")?;
        for f in fields {
            let unit = units::unit_of(name, &f.name).unwrap_or("");
            writeln!(w, "| `{}` | {} | {unit} |", f.name, type_of(&f.value))?;
        }
        Ok(())
    };
    match format {
        ContainerFormat::Struct(f) => fields(w, f)?,
        ContainerFormat::UnitStruct => writeln!(w, "(no fields)")?,
        ContainerFormat::NewTypeStruct(f) => writeln!(w, "the same as {}", type_of(f))?,
        ContainerFormat::TupleStruct(fs) => writeln!(
            w,
            "a tuple: ({})",
            fs.iter().map(type_of).collect::<Vec<_>>().join(", ")
        )?,
        ContainerFormat::Enum(variants) => {
            writeln!(w, "an enum (u32 index, then the variant's fields):")?;
            writeln!(w)?;
            writeln!(w, "| index | variant | fields |")?;
            writeln!(w, "|---|---|---|")?;
            let traced: BTreeMap<_, _> = variants.iter().collect();
            for (index, v) in traced {
                writeln!(
                    w,
                    "| {index} | `{}` | {} |",
                    v.name,
                    variant(name, &v.name, &v.value)
                )?;
            }
        }
    }
    writeln!(w)?;
    Ok(())
}

/// A variant's fields, each with its unit and frame when it has one.
fn variant(enum_name: &str, name: &str, v: &serde_reflection::VariantFormat) -> String {
    use serde_reflection::VariantFormat as V;
    let with_unit = |text: String, field: &str| match units::unit_of(enum_name, field) {
        Some(u) => format!("{text} ({u})"),
        None => text,
    };
    match v {
        V::Unit => "—".into(),
        V::NewType(f) => with_unit(type_of(f), name),
        V::Tuple(fs) => fs.iter().map(type_of).collect::<Vec<_>>().join(", "),
        V::Struct(fs) => fs
            .iter()
            .map(|f| {
                with_unit(
                    format!("`{}`: {}", f.name, type_of(&f.value)),
                    &format!("{name}.{}", f.name),
                )
            })
            .collect::<Vec<_>>()
            .join(", "),
        V::Variable(_) => "(not traced)".into(),
    }
}

/// A field's type as the document writes it: Rust's names, a link for a named type.
fn type_of(f: &Format) -> String {
    match f {
        Format::TypeName(n) => format!("[{n}](#{})", anchor(n)),
        Format::Unit => "()".into(),
        Format::Bool => "bool".into(),
        Format::I8 => "i8".into(),
        Format::I16 => "i16".into(),
        Format::I32 => "i32".into(),
        Format::I64 => "i64".into(),
        Format::I128 => "i128".into(),
        Format::U8 => "u8".into(),
        Format::U16 => "u16".into(),
        Format::U32 => "u32".into(),
        Format::U64 => "u64".into(),
        Format::U128 => "u128".into(),
        Format::F32 => "f32".into(),
        Format::F64 => "f64".into(),
        Format::Char => "char".into(),
        Format::Str => "str".into(),
        Format::Bytes => "bytes".into(),
        Format::Option(f) => format!("option of {}", type_of(f)),
        Format::Seq(f) => format!("sequence of {}", type_of(f)),
        Format::Map { key, value } => format!("map {} → {}", type_of(key), type_of(value)),
        Format::Tuple(fs) => format!(
            "({})",
            fs.iter().map(type_of).collect::<Vec<_>>().join(", ")
        ),
        Format::TupleArray { content, size } => format!("[{}; {size}]", type_of(content)),
        Format::Variable(_) => "(not traced)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_expressions_cover_the_keys_they_should() {
        assert!(matches("cmar/r/sim/**", "cmar/r/sim/ground_truth"));
        assert!(matches("cmar/r/**", "cmar/r"));
        assert!(matches("cmar/*/odom", "cmar/r/odom"));
        assert!(!matches("cmar/r/sim/**", "cmar/r/sensors/odom"));
        assert!(!matches("cmar/r/odom", "cmar/r/odom/x"));
    }

    /// Every number field of every schema has its unit and frame, and every entry of the
    /// table names a field that exists.
    #[test]
    fn every_number_field_has_a_unit() {
        use serde_reflection::VariantFormat as V;
        fn numeric(f: &Format) -> bool {
            match f {
                Format::F32 | Format::F64 => true,
                Format::Option(f) | Format::Seq(f) => numeric(f),
                Format::TupleArray { content, .. } => numeric(content),
                _ => false,
            }
        }
        let registry = trace_schemas().unwrap();
        let mut fields = Vec::new();
        for (name, format) in &registry {
            match format {
                ContainerFormat::Struct(fs) => fields.extend(
                    fs.iter()
                        .map(|f| (name.clone(), f.name.clone(), numeric(&f.value))),
                ),
                ContainerFormat::Enum(vs) => {
                    for v in vs.values() {
                        match &v.value {
                            V::NewType(f) => {
                                fields.push((name.clone(), v.name.clone(), numeric(f)))
                            }
                            V::Struct(fs) => fields.extend(fs.iter().map(|f| {
                                (
                                    name.clone(),
                                    format!("{}.{}", v.name, f.name),
                                    numeric(&f.value),
                                )
                            })),
                            _ => {}
                        }
                    }
                }
                _ => {}
            }
        }
        for (t, f, numeric) in &fields {
            assert!(
                !numeric || units::unit_of(t, f).is_some(),
                "{t}.{f} is a number without a unit: add it to contract/units.rs"
            );
        }
        for (t, f, _) in units::UNITS {
            assert!(
                fields.iter().any(|(a, b, _)| a == t && b == f),
                "contract/units.rs names {t}.{f}, which no schema has"
            );
        }
    }

    /// The committed document is what the code says (`cmar contract` rewrites it).
    #[test]
    fn the_committed_contract_is_current() {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let params = crate::net::load_params(&repo.join("config/cmar.toml")).unwrap();
        let committed = std::fs::read_to_string(repo.join("docs/CONTRACT.md")).unwrap();
        assert!(
            render(&params).unwrap() == committed,
            "docs/CONTRACT.md is stale: run `cmar contract` and commit it"
        );
        let committed =
            std::fs::read_to_string(repo.join("python/cmar/contract_registry.json")).unwrap();
        assert!(
            registry_json().unwrap() == committed,
            "python/cmar/contract_registry.json is stale: run `cmar contract` and commit it"
        );
    }
}
