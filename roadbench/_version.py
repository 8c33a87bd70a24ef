__version__ = "0.2.0"

#: Releases whose results are exactly those of an earlier release: ``{release: earlier}``.
#: A result's key holds the roadbench version (``roadbench.bench.store.key_fields``), so
#: without an entry here every committed row would be recomputed under a new release.
#: A release that changes no result (0.2.0 adds packaging, ``submit``, ``evaluate``, the
#: plugin CI and ``check --allow-new``) keys its rows as the earlier one; a release that
#: changes any result gets no entry. Rows still record the release that wrote them.
SAME_RESULTS_AS: dict[str, str] = {"0.2.0": "0.1.0"}


def results_version(version: str) -> str:
    """The release whose results ``version`` reproduces (itself unless listed in
    :data:`SAME_RESULTS_AS`): what a result's key holds."""
    seen = set()
    while version in SAME_RESULTS_AS and version not in seen:
        seen.add(version)
        version = SAME_RESULTS_AS[version]
    return version
