"""Sessions end when idle, when old, on sign-out, and when the store is full (counted);
failed sign-ins are limited per address."""

from __future__ import annotations

from cloud.auth import Principal, Role
from cloud.dashboard.sessions import SessionStore, SignInLimiter

ALICE = Principal(Role.ADMIN, None, "alice")


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_a_session_is_found_by_its_id_and_holds_the_principal_and_a_csrf_token():
    store = SessionStore(idle=60, max_age=600, max_sessions=10)
    sid, session = store.create(ALICE)
    assert store.get(sid) is session and session.principal is ALICE
    assert session.csrf_matches(session.csrf) and not session.csrf_matches("forged")
    assert not session.csrf_matches(None)
    assert store.get("some-other-id") is None and store.get(None) is None
    assert sid not in session.csrf  # two independent secrets


def test_a_session_unused_longer_than_idle_ends_and_use_renews_it():
    clock = Clock()
    store = SessionStore(idle=60, max_age=600, max_sessions=10, clock=clock)
    sid, _ = store.create(ALICE)
    clock.t += 50
    assert store.get(sid) is not None  # renewed
    clock.t += 50
    assert store.get(sid) is not None
    clock.t += 61
    assert store.get(sid) is None and len(store) == 0


def test_a_session_ends_max_age_after_sign_in_even_when_used():
    clock = Clock()
    store = SessionStore(idle=60, max_age=100, max_sessions=10, clock=clock)
    sid, _ = store.create(ALICE)
    for _ in range(3):
        clock.t += 40
        last = store.get(sid)
    assert last is None


def test_sign_out_ends_the_session():
    store = SessionStore(idle=60, max_age=600, max_sessions=10)
    sid, _ = store.create(ALICE)
    assert store.end(sid) is True
    assert store.get(sid) is None and store.end(sid) is False


def test_a_full_store_ends_the_least_recently_used_session_and_counts_it():
    evicted = []
    store = SessionStore(idle=60, max_age=600, max_sessions=2, on_evict=lambda: evicted.append(1))
    a, _ = store.create(ALICE)
    b, _ = store.create(ALICE)
    store.get(a)  # a is now the more recent
    c, _ = store.create(ALICE)
    assert store.get(b) is None and store.get(a) is not None and store.get(c) is not None
    assert len(store) == 2 and evicted == [1]


def test_failed_sign_ins_are_limited_per_address_for_the_window():
    clock = Clock()
    limiter = SignInLimiter(failures=3, window=60, clock=clock)
    for _ in range(3):
        assert limiter.allowed("10.0.0.1")
        limiter.failed("10.0.0.1")
    assert not limiter.allowed("10.0.0.1")
    assert limiter.allowed("10.0.0.2")  # another address is not affected
    clock.t += 61
    assert limiter.allowed("10.0.0.1")


def test_the_limiter_tracks_a_bounded_number_of_addresses():
    limiter = SignInLimiter(failures=1, window=60, max_clients=2)
    for address in ("a", "b", "c"):
        limiter.failed(address)
    assert limiter.allowed("a")  # forgotten: the oldest went first
    assert not limiter.allowed("b") and not limiter.allowed("c")
