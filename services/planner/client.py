"""Python client of the planner service: `PlannerClient(...).plan(request) -> PlanReply`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import msgspec
import zenoh

from paas import bus
from schemas import keys
from schemas.planner import PlanReply, PlanRequest


class PlannerError(Exception):
    """The planner could not be asked or its answer could not be read."""


class PlannerUnavailable(PlannerError):  # noqa: N818 (public API name)
    """No planner replica serves the plan key (or the router is unreachable)."""


class PlannerTimeout(PlannerError):  # noqa: N818 (public API name)
    """A replica took the request but no reply arrived within the timeout."""


class PlannerClient:
    """Sends PlanRequests to whichever planner replica Zenoh picks.

    Pass an open `session` (not closed by the client) or `connect` endpoints (the
    client opens and owns its session; default `$PAAS_ZENOH_CONNECT` or the local router).
    A reply with status "error" is returned, not raised: it is an answer.
    """

    def __init__(
        self,
        session: zenoh.Session | None = None,
        *,
        connect: Sequence[str] | None = None,
        timeout: float = 1.0,
    ) -> None:
        if session is not None and connect is not None:
            raise ValueError("pass either session or connect, not both")
        self.timeout = timeout
        self._own = session is None
        if session is None:
            try:
                session = bus.open_session(connect)
            except zenoh.ZError as exc:
                raise PlannerUnavailable(f"cannot reach a router: {exc}") from exc
        self.session = session
        # one declared querier for the plan key: less client work per query than session.get (paas.bus)
        self._querier = bus.FirstReplyQuerier(session, keys.PLANNER_PLAN, timeout=timeout)

    def plan_raw(
        self, payload: bytes, timeout: float | None = None, *, sent: Callable[[], None] | None = None
    ) -> bytes:
        """Send request bytes as they are; returns the reply bytes of the first replica that answered.

        `sent()` runs once the request has left, while the planner works (with a `timeout` other than the
        client's own: just before sending)."""
        timeout = self.timeout if timeout is None else timeout
        try:
            # the first ok reply, without waiting for the rest of the stream (replicas that let it go)
            if timeout == self._querier.timeout:
                return self._querier.ask(payload, sent=sent)
            if sent is not None:
                sent()
            return bus.query_first(self.session, keys.PLANNER_PLAN, payload, timeout=timeout).payload
        except bus.NoReplyError as exc:
            raise PlannerUnavailable(f"no planner serves {keys.PLANNER_PLAN}") from exc
        except bus.QueryTimeoutError as exc:
            raise PlannerTimeout(f"no planner reply within {timeout:g} s") from exc
        except bus.QueryFailedError as exc:
            raise PlannerError(str(exc)) from exc

    def plan(self, request: PlanRequest | Mapping[str, Any], timeout: float | None = None) -> PlanReply:
        """Send one request (a PlanRequest, or a dict in the wire layout) and return the decoded reply."""
        payload = bus.encode(request if isinstance(request, PlanRequest) else dict(request))
        raw = self.plan_raw(payload, timeout)
        try:
            return bus.decode(raw, PlanReply)
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise PlannerError(f"undecodable reply: {exc}") from exc

    def close(self) -> None:
        if not self.session.is_closed():
            self._querier.undeclare()
        if self._own and not self.session.is_closed():
            self.session.close()

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
