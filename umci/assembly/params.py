"""Each session's parameters, from the plan and its profile: one function per end.

A one-link scenario (every ROV on the operator's one link, the MERBOTS experiment)
runs the operator's fixed cycle, whose parameters follow from the profile and the
link's modem (:class:`~umci.stack.cycle.OneLink`); any other runs the multi-hop TDMA,
whose trunks, patience and heartbeat timeouts follow from the whole plan
(:class:`~umci.stack.plan.Plan`). Both runtimes build their sessions from here, so
a node has the same parameters in virtual and in real time.
"""

from __future__ import annotations

from umci.stack.cycle import OneLink, is_one_link
from umci.stack.operator_session import OperatorParams
from umci.stack.plan import Plan
from umci.stack.recovery import RecoveryParams
from umci.stack.rov_session import RovParams
from umci.stack.topology import Topology


def operator_link(topology: Topology) -> str:
    """The operator's first link: on a one-link scenario, the one every ROV is on."""
    return topology.links_of(topology.operator.name)[0].name


def fixed_cycle(plan: Plan) -> OneLink | None:
    """The operator's fixed cycle on its one link (None: a multi-hop scenario)."""
    if not is_one_link(plan.topology):
        return None
    return OneLink(plan.profile, plan.models[operator_link(plan.topology)])


def operator_params(plan: Plan, rov: str) -> OperatorParams:
    """The parameters of the operator's session with ``rov``: the fixed cycle's, or the
    one-link defaults with the plan's trunk and an acceptance timeout long enough for
    the path."""
    cycle = fixed_cycle(plan)
    if cycle is not None:
        return cycle.operator_params()
    return OperatorParams(
        trunk_len=plan.trunk[rov],
        compact_sticks=plan.profile.compact_sticks,
        accept_timeout_s=plan.accept_timeout_s(rov, OperatorParams().accept_timeout_s),
    )


def rov_params(plan: Plan, rov: str) -> RovParams:
    """The parameters of ``rov``'s session: the fixed cycle's, or the plan's trunk and a
    heartbeat timeout that the path's status interval allows."""
    cycle = fixed_cycle(plan)
    if cycle is not None:
        return cycle.rov_params()
    profile = plan.profile
    return RovParams(
        trunk_len=plan.trunk[rov],
        report_recovery=profile.report_recovery,
        status_first=profile.status_first,
        recovery=RecoveryParams(timeout_s=plan.heartbeat_timeout_s(rov)),
    )
