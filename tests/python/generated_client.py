"""Use a Python client generated from the served OpenAPI document (`openapi-python-client`), as a
user who generates one would: argv[1] is the directory holding the generated package
`motion_rest`, argv[2] the server's REST base URL, argv[3] the id of an ended, recorded session.

Every call is parsed by the generated models, which refuse a response that lacks a field the
document calls required, so an answer that drifted from the document fails here. Prints one line
per operation and `generated client ok: N operations`; exits non-zero at the first failure."""
import sys

sys.path.insert(0, sys.argv[1])

from motion_rest import Client  # noqa: E402
from motion_rest.api.presets import list_presets, show_preset  # noqa: E402
from motion_rest.api.server import show_health  # noqa: E402
from motion_rest.api.sessions import (  # noqa: E402
    compare_session,
    list_samples,
    list_sessions,
    show_session,
)
from motion_rest.api.campaigns import list_questionnaires  # noqa: E402
from motion_rest.models import CompareBody, Problem  # noqa: E402

base_url, session_id = sys.argv[2], sys.argv[3]
client = Client(base_url=base_url, raise_on_unexpected_status=True)
done = 0


def check(name, ok, what):
    global done
    if not ok:
        print(f"{name}: {what}")
        sys.exit(1)
    done += 1
    print(f"{name}: ok")


health = show_health.sync(client=client)
check("showHealth", health.status == "ok" and health.storage.ok, f"answered {health!r}")

presets = list_presets.sync(client=client)
cueing = [p.name for p in presets if p.kind == "cueing"]
check("listPresets", "moog-mb-e" in cueing, f"cueing presets {cueing}")

preset = show_preset.sync("cueing", "moog-mb-e", client=client)
check("showPreset", "[" in preset.toml, f"answered {preset!r}")

page = list_sessions.sync(client=client, limit=10)
ids = [s.id for s in page.sessions]
check("listSessions", session_id in ids, f"{session_id} not among {ids}")

detail = show_session.sync(session_id, client=client)
check(
    "showSession",
    detail.id == session_id and detail.sample_count > 0 and detail.phase == "PARKED",
    f"answered {detail!r}",
)

samples = list_samples.sync(session_id, client=client, every=1000)
expected = (detail.sample_count + 999) // 1000
check(
    "listSamples",
    len(samples.samples) >= expected,
    f"{len(samples.samples)} samples of every 1000th of {detail.sample_count} commands",
)

compared = compare_session.sync_detailed(
    session_id,
    client=client,
    body=CompareBody.from_dict({"cueing": [{"preset": "moog-mb-e"}]}),
)
names = [c.name for c in compared.parsed.columns]
check("compareSession", compared.status_code == 200 and len(names) == 2, f"columns {names}")

questionnaires = list_questionnaires.sync(client=client)
check("listQuestionnaires", len(questionnaires) > 0, f"answered {questionnaires!r}")

missing = show_session.sync("no-such-session", client=client)
check(
    "showSession (unknown id)",
    isinstance(missing, Problem) and missing.status == 404,
    f"answered {missing!r}",
)

print(f"generated client ok: {done} operations")
