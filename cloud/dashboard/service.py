"""The dashboard's long-lived parts of one app: sessions, the sign-in limiter, the feed of
instructions, the prediction resolver, and its metrics (in the app's registry)."""

from __future__ import annotations

from collections.abc import Iterable

from prometheus_client import Counter, Gauge

from cloud.api.deps import Services
from cloud.dashboard.feed import Feed
from cloud.dashboard.sessions import SessionStore, SignInLimiter
from cloud.dashboard.views import Resolver
from cloud.metrics import Metrics
from cloud.settings import Settings

__all__ = ["Dashboard"]


class Dashboard:
    """Built with the app; ``start`` (in the lifespan, once the hub and store exist) attaches
    the feed. Stored on ``app.state.dashboard``."""

    def __init__(self, settings: Settings, metrics: Metrics, configured: Iterable[str]) -> None:
        self.settings = settings
        self.configured = list(configured)
        self.limiter = SignInLimiter()
        self.feed: Feed | None = None
        self.resolver: Resolver | None = None
        r = metrics.registry
        self.signins = Counter(
            "hrc_cloud_dashboard_signins",
            "Dashboard sign-in attempts, by result: ok, refused (unknown token or a role that "
            "may not sign in), limited (too many failures from one address: 429).",
            ["result"],
            registry=r,
        )
        self.dropped = Counter(
            "hrc_cloud_dashboard_dropped",
            "Dashboard items dropped, by what: session (the least recent one, the store was "
            "full), focus_row (a cell view's stream fell behind; the page is told).",
            ["what"],
            registry=r,
        )
        self.sessions = SessionStore(
            settings.dashboard_session_idle,
            settings.dashboard_session_max,
            settings.dashboard_max_sessions,
            on_evict=self.dropped.labels("session").inc,
        )
        self.refused_streams = Counter(
            "hrc_cloud_dashboard_streams_refused",
            "Dashboard event streams refused (503) because dashboard_max_streams were open.",
            registry=r,
        )
        Gauge("hrc_cloud_dashboard_sessions", "Dashboard sessions alive.", registry=r).set_function(
            lambda: len(self.sessions)
        )
        Gauge(
            "hrc_cloud_dashboard_streams", "Dashboard event streams open.", registry=r
        ).set_function(lambda: self.feed.streams if self.feed else 0)

    def start(self, services: Services) -> None:
        self.feed = Feed(
            services.hub,
            self.settings.stale_after,
            self.configured,
            on_drop=self.dropped.labels("focus_row").inc,
        )
        self.resolver = Resolver(services.store)
