-- Sessions: one row per cueing session (live or replay), DESIGN.md §8 and §10.
-- Applied by the server at start-up (sqlx::migrate!). Never edit a migration once released:
-- add a new one.
CREATE TABLE sessions (
    id                TEXT PRIMARY KEY NOT NULL,           -- UUID, also the recording's file name
    created_at        TEXT NOT NULL,                       -- RFC 3339, UTC
    ended_at          TEXT,                                -- RFC 3339, UTC; NULL while running
    cueing_config     TEXT NOT NULL,                       -- resolved cueing TOML
    platform_config   TEXT NOT NULL,                       -- resolved platform TOML
    pilot             TEXT,
    campaign          TEXT,
    condition         TEXT,
    task              TEXT,
    notes             TEXT,
    phase             TEXT NOT NULL
        CHECK (phase IN ('ENGAGING', 'ACTIVE', 'PARKING', 'PARKED', 'FAULTED')),
    end_reason        TEXT,                                -- why it ended; 'aborted: ...' after a crash
    sample_count      INTEGER NOT NULL DEFAULT 0 CHECK (sample_count >= 0),
    rejected_count    INTEGER NOT NULL DEFAULT 0 CHECK (rejected_count >= 0),
    fidelity_report   TEXT,                                -- JSON (motion_cueing::FidelityReport)
    recording_path    TEXT,                                -- relative to the data directory
    parent_session_id TEXT REFERENCES sessions (id)        -- the session a replay was made from
);

CREATE INDEX sessions_created_at ON sessions (created_at);
CREATE INDEX sessions_parent ON sessions (parent_session_id);
