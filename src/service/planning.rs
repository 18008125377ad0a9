//! PlanPath's domain: one plan on a scene, within the request's deadline,
//! on one of a bounded number of planning slots, admitted fairly across
//! tenants ([`super::fair`]).
//!
//! The handler resolves the target (a stored map version or an inline map)
//! and converts the request; this module picks the planner, waits for a
//! slot (in its tenant's queue, under its tenant's cap), runs [`tig_core::pipeline::plan_path`] on the blocking pool, and
//! turns the pipeline's outcome into an answer or a [`ServiceError`]: "no
//! path" is an answer, except when the deadline or a cancellation cut the
//! search short, which are errors.

use super::cpu::blocking;
use super::deadline::CancelOnDrop;
use super::fair::FairSlots;
use super::quota::TenantQuota;
use super::status::ServiceError;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tig_core::geometry::Point;
use tig_core::map::{Clearance, Map, ObstacleId};
use tig_core::pipeline::{plan_path, PlanFailure, PlannedPath};
use tig_core::planner::{Budget, NoPathReason, Planner, PlannerKind, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;

/// How one plan is made: the planner, the smoothing and the budget.
#[derive(Debug, Clone)]
pub struct PlanSetup {
    /// S-TIG with the requested parameters (flights always use it).
    pub stig: STig,
    /// Another planner to plan with instead, when one was asked for.
    pub baseline: Option<PlannerKind>,
    pub smoothing: Option<SmoothParams>,
    pub budget: Budget,
}

/// What one plan found.
#[derive(Debug, Clone)]
// One per plan, moved once into its conversion: boxing the path would buy
// nothing.
#[allow(clippy::large_enum_variant)]
pub enum PlanAnswer {
    Path(PlannedPath),
    /// No path, for a reason other than the deadline or a cancellation.
    NoPath {
        planner: &'static str,
        reason: NoPathReason,
        expansions: usize,
        plan_time: Duration,
        /// The model the map was planned under.
        clearance: Clearance,
    },
}

/// Checks that both ends of a query are inside the bounds and outside every
/// inflated obstacle, start first.
pub fn check_endpoints(map: &Map, start: &Point, goal: &Point) -> Result<(), ServiceError> {
    map.validate_endpoint("start", start)?;
    map.validate_endpoint("goal", goal)?;
    Ok(())
}

/// The obstacles a "no path" reason names: the wall that separates start
/// and goal, or the obstacle over the goal.
pub fn named_obstacles(reason: &NoPathReason) -> &[ObstacleId] {
    match reason {
        NoPathReason::Separated { wall, .. } => wall,
        NoPathReason::GoalCovered { obstacle } => std::slice::from_ref(obstacle),
        NoPathReason::SearchExhausted
        | NoPathReason::ExpansionLimit { .. }
        | NoPathReason::GridTooLarge { .. }
        | NoPathReason::LocalMinimum { .. }
        | NoPathReason::SamplesExhausted { .. }
        | NoPathReason::Infeasible(_)
        | NoPathReason::DeadlineExceeded
        | NoPathReason::Cancelled => &[],
    }
}

/// The PlanPath computations of one server.
#[derive(Clone)]
pub struct Planning {
    /// Computations running at once (`ServiceConfig::plan_workers`).
    slots: FairSlots,
    workers: usize,
}

impl Planning {
    pub fn new(workers: usize) -> Planning {
        Planning { slots: FairSlots::new(workers.max(1)), workers: workers.max(1) }
    }

    /// Plans from `start` to `goal` (already checked with
    /// [`check_endpoints`]) on `scene` for `quota`'s tenant, answering by
    /// `deadline`.
    pub async fn plan(
        &self,
        scene: Arc<Scene>,
        start: Point,
        goal: Point,
        mut setup: PlanSetup,
        deadline: Instant,
        quota: &TenantQuota,
    ) -> Result<PlanAnswer, ServiceError> {
        let cancel = CancelOnDrop::new();
        setup.budget.deadline = Some(deadline);
        setup.budget.cancel = Some(cancel.flag());
        let planner: Box<dyn Planner + Send + Sync> = match setup.baseline {
            None => Box::new(setup.stig.clone()),
            Some(kind) => kind.planner(),
        };
        let planner_name = planner.name();
        let clearance = scene.clearance();
        let slots = self.slots.clone();
        let (tenant, cap) = (quota.tenant().to_string(), quota.plan_slots(self.workers));
        let work = async move {
            // A slot first, so queued plans wait here, cheaply, instead
            // of as blocking threads that the OS keeps switching between.
            // Dropped by the timeout below, a waiting plan leaves its queue.
            let slot = slots.acquire(&tenant, cap).await.map_err(|_| ServiceError::ShuttingDown)?;
            blocking(move || {
                let _slot = slot;
                // The planning itself, apart from the wait for a slot, in a
                // request's trace.
                let _span = tracing::info_span!("plan", planner = planner_name).entered();
                Ok(plan_path(&scene, planner.as_ref(), start, goal, setup.smoothing.as_ref(), &setup.budget))
            })
            .await
        };
        // The planner checks the deadline itself; this answers on time
        // even when one step of its work overruns it (the guard then
        // cancels the abandoned plan).
        let planned = match tokio::time::timeout_at(deadline.into(), work).await {
            Ok(r) => r?,
            Err(_) => return Err(ServiceError::DeadlineExceeded),
        };
        drop(cancel);
        match planned {
            Ok(path) => Ok(PlanAnswer::Path(path)),
            Err(PlanFailure::NoPath(no)) => match no.reason {
                NoPathReason::DeadlineExceeded => Err(ServiceError::DeadlineExceeded),
                NoPathReason::Cancelled => Err(ServiceError::Cancelled),
                reason => Ok(PlanAnswer::NoPath {
                    planner: planner_name,
                    reason,
                    expansions: no.stats.expansions,
                    plan_time: no.stats.plan_time,
                    clearance,
                }),
            },
            Err(e @ PlanFailure::Rejected { .. }) => Err(ServiceError::Plan(e)),
        }
    }
}
