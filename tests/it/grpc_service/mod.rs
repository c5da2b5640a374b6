//! The gRPC side against a real server on port 0, with a tonic client on
//! the HTTP port: every example scene plans over gRPC exactly as over
//! JSON; `Export` answers the HTTP export's bytes; a stream of 100 scenes
//! is answered completely; invalid input, overload, auth, deadlines and
//! panics give the right status codes; health checking and reflection
//! answer. What must be slow (a busy worker, a plan computing past its
//! deadline) is held on its worker by the delay test hook, not computed.

use crate::support::{
    engine_scene, example_names, example_value, expect_problem, mobility_request, scene, until_busy,
    zero_elapsed_value, TestServer, DELAY_HEADER, HOLD,
};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use tonic::transport::Channel;
use tonic::{Code, Request};
use tonic_types::StatusExt;
use viapoint::service::grpc::proto;
use viapoint::service::grpc::proto::planner_client::PlannerClient;

pub(super) async fn channel(s: &TestServer) -> Channel {
    Channel::from_shared(format!("http://{}", s.addr)).unwrap().connect().await.expect("gRPC connects to the HTTP port")
}

pub(super) async fn client(s: &TestServer) -> PlannerClient<Channel> {
    PlannerClient::new(channel(s).await)
}

/// `msg` with the delay test hook's metadata: its plan is held `hold` on
/// its worker (the server needs `--test-hooks`), as computing.
pub(super) fn held<T>(msg: T, hold: Duration) -> Request<T> {
    let mut req = Request::new(msg);
    req.metadata_mut().insert(DELAY_HEADER, hold.as_millis().to_string().parse().unwrap());
    req
}

mod connections;
mod convert;
mod equivalence;
mod refusals;
mod service;

use convert::*;
use equivalence::grpc_web_frames;
