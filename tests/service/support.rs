//! Shared by every module: a server on an ephemeral port and its client,
//! small builders for maps, obstacles and requests, the example maps, and
//! reading the answers back (the stored scene, error codes, stream events).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tig_core::geometry::Point;
use tig_core::map::{Bounds, Map, MapFile, Obstacle, ObstacleId};
use tig_core::scene::Scene;
use tig_planner::service::pb;
use tig_planner::service::pb::planner_service_client::PlannerServiceClient;
use tig_planner::service::{self, ServiceConfig};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tonic::transport::Channel;
use tonic::Code;

pub type Client = PlannerServiceClient<Channel>;

pub struct Server {
    pub addr: String,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<Result<(), service::ServeError>>,
}

impl Server {
    pub async fn start(config: ServiceConfig) -> Server {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = format!("http://{}", listener.local_addr().unwrap());
        let (tx, rx) = oneshot::channel();
        let task = tokio::spawn(service::run(listener, config, async {
            let _ = rx.await;
        }));
        Server { addr, stop: Some(tx), task }
    }

    pub async fn client(&self) -> Client {
        self.try_client().await.unwrap()
    }

    pub async fn try_client(&self) -> Result<Client, tonic::transport::Error> {
        let channel = tonic::transport::Endpoint::from_shared(self.addr.clone()).unwrap().connect().await?;
        Ok(PlannerServiceClient::new(channel).max_decoding_message_size(64 << 20))
    }

    /// Signals shutdown and waits for the server to return.
    pub async fn shutdown(mut self) -> Duration {
        let t = Instant::now();
        let _ = self.stop.take().unwrap().send(());
        tokio::time::timeout(Duration::from_secs(20), self.task)
            .await
            .expect("server stops")
            .unwrap()
            .unwrap();
        t.elapsed()
    }
}

/// The real `tig serve`, its log (stderr) read line by line on a thread.
pub struct Tig {
    pub child: std::process::Child,
    /// `http://127.0.0.1:PORT`, whatever address it bound.
    pub addr: String,
    log: std::sync::mpsc::Receiver<String>,
    /// The lines read so far.
    pub lines: Vec<String>,
}

impl Tig {
    /// `tig serve --store memory --log-format json ARGS`.
    pub fn serve(args: &[&str]) -> Tig {
        Tig::serve_with(&[&["--log-format", "json"][..], args].concat(), &[])
    }

    /// `tig serve --store memory ARGS` with `env` set, once it logged the
    /// address it listens on (text or JSON).
    pub fn serve_with(args: &[&str], env: &[(&str, &str)]) -> Tig {
        let mut child = Command::new(env!("CARGO_BIN_EXE_tig"))
            .args(["serve", "--store", "memory"])
            .args(args)
            .env_remove("TIG_LOG_FORMAT")
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("tig serve starts");
        let (tx, log) = std::sync::mpsc::channel();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut tig = Tig { child, addr: String::new(), log, lines: Vec::new() };
        let port = loop {
            let line = tig.next_line().expect("the server logs its address");
            if !line.contains("listening") {
                continue;
            }
            let Some(i) =
                line.find("\"addr\":\"").map(|i| i + 8).or_else(|| line.find("addr=").map(|i| i + 5))
            else {
                continue;
            };
            let rest = &line[i..];
            let addr = &rest[..rest.find(['"', ' ']).unwrap_or(rest.len())];
            break addr.rsplit_once(':').unwrap().1.to_string();
        };
        tig.addr = format!("http://127.0.0.1:{port}");
        tig
    }

    pub fn next_line(&mut self) -> Option<String> {
        let line = self.log.recv_timeout(Duration::from_secs(20)).ok()?;
        self.lines.push(line.clone());
        Some(line)
    }

    /// Reads the lines logged within `wait`, into [`Tig::lines`].
    pub fn read_for(&mut self, wait: Duration) {
        let until = Instant::now() + wait;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            match self.log.recv_timeout(left) {
                Ok(line) => self.lines.push(line),
                Err(_) => return,
            }
        }
    }

    /// SIGTERM once it serves, then every line it logged, up to its exit.
    pub fn stop(mut self) -> Vec<String> {
        // Its SIGTERM handler is in place once it answers (before, the
        // signal would kill it outright).
        let serving = (0..100).any(|_| {
            let health = Command::new(env!("CARGO_BIN_EXE_tig"))
                .args(["health", "--addr", self.addr.trim_start_matches("http://")])
                .output()
                .unwrap();
            health.status.success() || {
                std::thread::sleep(Duration::from_millis(50));
                false
            }
        });
        assert!(serving, "{:#?}", self.lines);
        let ok =
            Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().unwrap().success();
        assert!(ok);
        while self.next_line().is_some() {}
        assert!(self.child.wait().unwrap().success());
        self.lines
    }
}

pub fn config() -> ServiceConfig {
    ServiceConfig { drain_timeout: Duration::from_secs(2), ..ServiceConfig::default() }
}

pub fn p(x: f64, y: f64) -> pb::Point {
    pb::Point { x, y }
}

pub fn num(n: i64) -> pb::ObstacleId {
    pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Num(n)) }
}

pub fn name(s: &str) -> pb::ObstacleId {
    pb::ObstacleId { kind: Some(pb::obstacle_id::Kind::Name(s.into())) }
}

pub fn circle(id: pb::ObstacleId, x: f64, y: f64, r: f64) -> pb::Obstacle {
    pb::Obstacle { id: Some(id), x, y, a: r, b: r, theta: 0.0 }
}

/// A 400 x 200 map, margin 2, with one obstacle in the middle.
pub fn corridor() -> pb::MapSpec {
    pb::MapSpec {
        name: "corridor".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: 400.0, ymax: 200.0 }),
        safety_margin: 2.0,
        clearance_model: 0,
        obstacles: vec![circle(num(1), 200.0, 100.0, 20.0)],
    }
}

pub fn example(name: &str) -> MapFile {
    let path = format!("{}/examples/maps/{name}.json", env!("CARGO_MANIFEST_DIR"));
    MapFile::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

pub async fn create(client: &mut Client, id: &str, spec: pb::MapSpec) -> pb::Map {
    client
        .create_map(pb::CreateMapRequest { map_id: id.into(), spec: Some(spec), ..Default::default() })
        .await
        .unwrap()
        .into_inner()
}

pub fn add(o: pb::Obstacle) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Add(o)) }
}

pub fn update(o: pb::Obstacle) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Update(o)) }
}

pub fn remove(id: pb::ObstacleId) -> pb::ObstacleChange {
    pb::ObstacleChange { change: Some(pb::obstacle_change::Change::Remove(id)) }
}

pub async fn change(
    client: &mut Client,
    map_id: &str,
    expected: Option<u64>,
    changes: Vec<pb::ObstacleChange>,
) -> Result<pb::UpdateObstaclesResponse, tonic::Status> {
    client
        .update_obstacles(pb::UpdateObstaclesRequest {
            map_id: map_id.into(),
            expected_version: expected,
            changes,
            ..Default::default()
        })
        .await
        .map(|r| r.into_inner())
}

/// Starts flight `flight_id` along the low lane (y = 20) of a [`corridor`]
/// map, clear of its obstacle.
pub async fn low_lane_flight(client: &mut Client, map_id: &str, flight_id: &str) {
    client
        .start_flight(pb::StartFlightRequest {
            map_id: map_id.into(),
            flight_id: flight_id.into(),
            start: Some(p(10.0, 20.0)),
            goal: Some(p(390.0, 20.0)),
            ..Default::default()
        })
        .await
        .unwrap();
}

pub fn plan_on(map_id: &str, version: u64, start: pb::Point, goal: pb::Point) -> pb::PlanPathRequest {
    pb::PlanPathRequest {
        target: Some(pb::plan_path_request::Target::MapId(map_id.into())),
        version,
        start: Some(start),
        goal: Some(goal),
        options: None,
    }
}

pub fn core_points(ps: &[pb::Point]) -> Vec<Point> {
    ps.iter().map(|q| Point::new(q.x, q.y)).collect()
}

/// The scene of `map` as the server stores it, from GetMap.
pub async fn scene_at(client: &mut Client, map_id: &str, version: u64) -> Scene {
    let m = client.get_map(pb::GetMapRequest { map_id: map_id.into(), version }).await.unwrap().into_inner();
    assert_eq!(m.version, version);
    scene_of(m)
}

/// The scene of a GetMap answer.
pub fn scene_of(m: pb::Map) -> Scene {
    let spec = m.spec.unwrap();
    let b = spec.bounds.unwrap();
    let obstacles = spec
        .obstacles
        .iter()
        .map(|o| Obstacle {
            id: match o.id.as_ref().unwrap().kind.as_ref().unwrap() {
                pb::obstacle_id::Kind::Num(n) => ObstacleId::Int(*n),
                pb::obstacle_id::Kind::Name(s) => ObstacleId::Str(s.clone()),
            },
            x: o.x,
            y: o.y,
            a: o.a,
            b: o.b,
            theta: o.theta,
        })
        .collect();
    Scene::new(Map {
        name: spec.name,
        bounds: Bounds::from([b.xmin, b.ymin, b.xmax, b.ymax]),
        safety_margin: spec.safety_margin,
        clearance: tig_planner::service::convert::clearance_model(spec.clearance_model).unwrap(),
        obstacles,
    })
    .unwrap()
}

pub fn code<T: std::fmt::Debug>(r: Result<T, tonic::Status>) -> (Code, String) {
    let e = r.expect_err("expected an error");
    (e.code(), e.message().to_string())
}

/// The next event on a stream, within 10 s.
pub async fn next_event(stream: &mut tonic::Streaming<pb::FlightEvent>) -> pb::FlightEvent {
    tokio::time::timeout(Duration::from_secs(10), stream.message())
        .await
        .expect("an event within 10 s")
        .expect("stream ok")
        .expect("stream still open")
}

/// A lattice of `n * n` small obstacles: slow to plan across, for deadline
/// and load tests. Under `eq1`: these tests are about deadlines, load and
/// the store, and under `offset` (the default) building the scene alone
/// costs about 55 ms per obstacle of this 3:1 shape in a debug build
/// (`Scene::new` fitting each obstacle's cover: `tig plan` on `lattice(60)`
/// took 216 s under offset against 0.6 s under eq1), which puts CreateMap
/// past its deadline before planning starts.
pub fn lattice(n: usize) -> pb::MapSpec {
    let mut obstacles = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (20.0 + 20.0 * i as f64 + (j % 3) as f64, 20.0 + 20.0 * j as f64 + (i % 5) as f64);
            obstacles.push(pb::Obstacle {
                id: Some(num((i * n + j) as i64)),
                x,
                y,
                a: 6.0,
                b: 2.0,
                theta: (i + 2 * j) as f64,
            });
        }
    }
    let side = 20.0 * (n as f64 + 1.0);
    pb::MapSpec {
        name: "lattice".into(),
        bounds: Some(pb::Bounds { xmin: 0.0, ymin: 0.0, xmax: side, ymax: side }),
        safety_margin: 1.0,
        clearance_model: pb::ClearanceModel::Eq1 as i32,
        obstacles,
    }
}
