//! The schema, one template for both backends, and the SQL that differs
//! between SQLite and PostgreSQL.

use super::Backend;

/// The first migration: robots, the command queue, the audit log, alerts.
/// `{ID}` is the backend's identity column.
const V1: &[&str] = &[
    "CREATE TABLE IF NOT EXISTS robots (
        id {ID},
        name TEXT NOT NULL UNIQUE,
        token_hash TEXT NOT NULL UNIQUE,
        created_ms BIGINT NOT NULL)",
    "CREATE TABLE IF NOT EXISTS commands (
        id {ID},
        plan_id TEXT NOT NULL,
        robot_id BIGINT NOT NULL REFERENCES robots(id),
        seq INTEGER NOT NULL,
        payload TEXT NOT NULL,
        status TEXT NOT NULL,
        attempts INTEGER NOT NULL DEFAULT 0,
        max_attempts INTEGER NOT NULL,
        lease_token TEXT,
        lease_until_ms BIGINT,
        result TEXT,
        updated_ms BIGINT NOT NULL,
        UNIQUE (plan_id, seq))",
    "CREATE INDEX IF NOT EXISTS commands_robot_status ON commands (robot_id, status)",
    "CREATE TABLE IF NOT EXISTS audit (
        id {ID},
        at_ms BIGINT NOT NULL,
        actor TEXT NOT NULL,
        action TEXT NOT NULL,
        subject TEXT NOT NULL,
        detail TEXT NOT NULL)",
    "CREATE TABLE IF NOT EXISTS alerts (
        id {ID},
        at_ms BIGINT NOT NULL,
        level TEXT NOT NULL,
        message TEXT NOT NULL,
        read INTEGER NOT NULL DEFAULT 0)",
];

/// The second migration: accounts, sessions, profiles, photos, analyses,
/// plans and robot capabilities. `{ID}` is the backend's identity column and
/// `{BLOB}` its byte type.
const V2: &[&str] = &[
    "CREATE TABLE users (
        id {ID},
        username TEXT NOT NULL UNIQUE,
        password_hash TEXT NOT NULL,
        roles TEXT NOT NULL,
        created_ms BIGINT NOT NULL)",
    "CREATE TABLE sessions (
        token_hash TEXT PRIMARY KEY,
        user_id BIGINT NOT NULL REFERENCES users(id),
        csrf TEXT NOT NULL,
        expires_ms BIGINT NOT NULL)",
    "CREATE TABLE login_failures (
        id {ID},
        username TEXT NOT NULL,
        at_ms BIGINT NOT NULL)",
    "CREATE INDEX login_failures_user ON login_failures (username, at_ms)",
    "CREATE TABLE profiles (
        id {ID},
        name TEXT NOT NULL,
        kind TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        UNIQUE (kind, name))",
    "CREATE TABLE profile_versions (
        id {ID},
        profile_id BIGINT NOT NULL REFERENCES profiles(id),
        version INTEGER NOT NULL,
        body TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        created_by TEXT NOT NULL,
        UNIQUE (profile_id, version))",
    "CREATE TABLE photos (
        hash TEXT PRIMARY KEY,
        content_type TEXT NOT NULL,
        width_px INTEGER NOT NULL,
        height_px INTEGER NOT NULL,
        size_bytes BIGINT NOT NULL,
        bytes {BLOB} NOT NULL,
        created_ms BIGINT NOT NULL)",
    "CREATE TABLE analyses (
        id {ID},
        created_ms BIGINT NOT NULL,
        created_by TEXT NOT NULL,
        parent_id BIGINT REFERENCES analyses(id),
        root_id BIGINT,
        photo_hash TEXT REFERENCES photos(hash),
        depth_hash TEXT REFERENCES photos(hash),
        profile_version_id BIGINT NOT NULL REFERENCES profile_versions(id),
        robot_version_id BIGINT NOT NULL REFERENCES profile_versions(id),
        scene TEXT NOT NULL,
        report TEXT NOT NULL)",
    "CREATE TABLE plans (
        id TEXT PRIMARY KEY,
        analysis_id BIGINT NOT NULL REFERENCES analyses(id),
        status TEXT NOT NULL,
        body TEXT NOT NULL,
        guidance TEXT NOT NULL,
        robot_id BIGINT REFERENCES robots(id),
        decided_by TEXT,
        decided_ms BIGINT,
        comment TEXT,
        superseded_by TEXT,
        updated_ms BIGINT NOT NULL)",
    "ALTER TABLE robots ADD COLUMN profile_id BIGINT REFERENCES profiles(id)",
    "ALTER TABLE robots ADD COLUMN stopped_ms BIGINT",
    "ALTER TABLE alerts ADD COLUMN subject TEXT NOT NULL DEFAULT ''",
];

/// The third migration: disabled accounts, and when a session was last used
/// (sessions of earlier versions count as idle and end).
const V3: &[&str] = &[
    "ALTER TABLE users ADD COLUMN disabled_ms BIGINT",
    "ALTER TABLE sessions ADD COLUMN seen_ms BIGINT NOT NULL DEFAULT 0",
];

/// The fourth migration: named rooms with the caregiver's standing facts,
/// and the room each analysis belongs to.
const V4: &[&str] = &[
    "CREATE TABLE rooms (
        id {ID},
        name TEXT NOT NULL UNIQUE,
        created_ms BIGINT NOT NULL,
        created_by TEXT NOT NULL)",
    "CREATE TABLE room_facts (
        id {ID},
        room_id BIGINT NOT NULL REFERENCES rooms(id),
        fact TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        created_by TEXT NOT NULL,
        removed_ms BIGINT,
        removed_by TEXT)",
    "CREATE INDEX room_facts_room ON room_facts (room_id)",
    "ALTER TABLE analyses ADD COLUMN room_id BIGINT REFERENCES rooms(id)",
];

/// The fifth migration: what robots report of themselves (their last
/// report, mode and battery; feedback on the command they run), when their
/// lost connection was alerted, and whether a caregiver took them out of
/// service; and the time of the view of the home a plan was approved on.
const V5: &[&str] = &[
    "ALTER TABLE robots ADD COLUMN seen_ms BIGINT",
    "ALTER TABLE robots ADD COLUMN mode TEXT",
    "ALTER TABLE robots ADD COLUMN battery_pct INTEGER",
    "ALTER TABLE robots ADD COLUMN lost_ms BIGINT",
    "ALTER TABLE robots ADD COLUMN out_of_service_ms BIGINT",
    "ALTER TABLE commands ADD COLUMN feedback TEXT",
    "ALTER TABLE commands ADD COLUMN feedback_ms BIGINT",
    "ALTER TABLE plans ADD COLUMN accepted_ms BIGINT",
];

/// The sixth migration: indexes for the look-ups that had scanned every
/// analysis: a plan's first delivery asks for a newer analysis of its room
/// (this scan took most of the database's time in the queue bench), the
/// versions of an analysis, a robot's observations of the last minute (its
/// rate limit), and the plans of an analysis.
const V6: &[&str] = &[
    "CREATE INDEX analyses_room_created ON analyses (room_id, created_ms)",
    "CREATE INDEX analyses_root ON analyses (root_id)",
    "CREATE INDEX analyses_by_created ON analyses (created_by, created_ms)",
    "CREATE INDEX plans_analysis ON plans (analysis_id)",
];

/// The tenth migration: an alert's life (raised, acknowledged, resolved)
/// with one open alert per dedupe key, its timeline, and the durable
/// outbox of its notifications. Alerts of earlier versions keep their
/// text; "high" ones become warnings, read ones acknowledged.
const V10: &[&str] = &[
    "ALTER TABLE alerts ADD COLUMN state TEXT NOT NULL DEFAULT 'open'",
    "ALTER TABLE alerts ADD COLUMN dedupe_key TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE alerts ADD COLUMN room_id BIGINT",
    "ALTER TABLE alerts ADD COLUMN family TEXT",
    "ALTER TABLE alerts ADD COLUMN times_seen BIGINT NOT NULL DEFAULT 1",
    "ALTER TABLE alerts ADD COLUMN last_seen_ms BIGINT NOT NULL DEFAULT 0",
    "ALTER TABLE alerts ADD COLUMN first_analysis_id BIGINT",
    "ALTER TABLE alerts ADD COLUMN last_analysis_id BIGINT",
    "ALTER TABLE alerts ADD COLUMN acked_by TEXT",
    "ALTER TABLE alerts ADD COLUMN acked_ms BIGINT",
    "ALTER TABLE alerts ADD COLUMN ack_note TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE alerts ADD COLUMN resolved_by TEXT",
    "ALTER TABLE alerts ADD COLUMN resolved_ms BIGINT",
    "ALTER TABLE alerts ADD COLUMN resolved_reason TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE alerts ADD COLUMN resolved_analysis_id BIGINT",
    "ALTER TABLE alerts ADD COLUMN resend_due_ms BIGINT",
    "ALTER TABLE alerts ADD COLUMN rounds BIGINT NOT NULL DEFAULT 0",
    "UPDATE alerts SET level = 'warning' WHERE level = 'high'",
    "UPDATE alerts SET state = 'acknowledged', acked_by = 'mars', acked_ms = at_ms WHERE read <> 0",
    "UPDATE alerts SET last_seen_ms = at_ms, dedupe_key = 'alert:' || CAST(id AS TEXT)",
    "CREATE UNIQUE INDEX alerts_open_key ON alerts (dedupe_key) WHERE state <> 'resolved'",
    "CREATE INDEX alerts_state ON alerts (state, id)",
    "CREATE TABLE alert_events (
        id {ID},
        alert_id BIGINT NOT NULL REFERENCES alerts(id),
        at_ms BIGINT NOT NULL,
        kind TEXT NOT NULL,
        actor TEXT NOT NULL,
        detail TEXT NOT NULL,
        dispatched INTEGER NOT NULL DEFAULT 1)",
    "CREATE INDEX alert_events_alert ON alert_events (alert_id, id)",
    "CREATE INDEX alert_events_undispatched ON alert_events (dispatched, id)",
    "CREATE TABLE notifications (
        id {ID},
        alert_id BIGINT NOT NULL REFERENCES alerts(id),
        dedupe_key TEXT NOT NULL,
        channel TEXT NOT NULL,
        kind TEXT NOT NULL,
        contact TEXT NOT NULL,
        reason TEXT NOT NULL,
        idem_key TEXT NOT NULL UNIQUE,
        status TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        due_ms BIGINT NOT NULL,
        attempts BIGINT NOT NULL DEFAULT 0,
        host TEXT NOT NULL DEFAULT '',
        bytes BIGINT NOT NULL DEFAULT 0,
        last_result TEXT NOT NULL DEFAULT '',
        delivered_ms BIGINT)",
    "CREATE INDEX notifications_due ON notifications (status, due_ms)",
    "CREATE INDEX notifications_alert ON notifications (alert_id, id)",
    "CREATE INDEX notifications_key ON notifications (dedupe_key, contact, created_ms)",
    "CREATE TABLE ack_links (
        token_hash TEXT PRIMARY KEY,
        alert_id BIGINT NOT NULL REFERENCES alerts(id),
        contact TEXT NOT NULL,
        expires_ms BIGINT NOT NULL,
        used_ms BIGINT)",
];

/// The eleventh migration: alert channels and contacts set on the
/// dashboard (a channel's secret sealed by the alerting service).
const V11: &[&str] = &[
    "CREATE TABLE alert_channels (
        name TEXT PRIMARY KEY,
        kind TEXT NOT NULL,
        url TEXT NOT NULL,
        username TEXT,
        secret {BLOB},
        topic_prefix TEXT,
        discovery_prefix TEXT,
        mail_from TEXT,
        mail_to TEXT,
        thumbnail BIGINT NOT NULL DEFAULT 0,
        updated_by TEXT NOT NULL,
        updated_ms BIGINT NOT NULL)",
    "CREATE TABLE alert_contacts (
        username TEXT PRIMARY KEY,
        position BIGINT NOT NULL,
        channels TEXT NOT NULL,
        min_level TEXT NOT NULL,
        quiet_hours TEXT,
        updated_ms BIGINT NOT NULL)",
];

/// The twelfth migration: watches (a room looked at on a schedule by a
/// camera's snapshot URL or a robot; a camera's secret sealed by the
/// watching service); on alerts, what a watch says of a person it follows,
/// the done plan whose result a new frame must show, and the rungs of the
/// ladder climbed early (a person who did not answer a robot).
const V12: &[&str] = &[
    "CREATE TABLE watches (
        id {ID},
        room_id BIGINT NOT NULL REFERENCES rooms(id),
        kind TEXT NOT NULL,
        url TEXT,
        username TEXT,
        secret {BLOB},
        robot_id BIGINT REFERENCES robots(id),
        viewpoint TEXT,
        every_s BIGINT NOT NULL,
        night_every_s BIGINT,
        night_hours TEXT,
        created_by TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        removed_ms BIGINT,
        next_run_ms BIGINT NOT NULL,
        last_run_ms BIGINT,
        last_result TEXT NOT NULL DEFAULT '',
        failures BIGINT NOT NULL DEFAULT 0,
        frames BIGINT NOT NULL DEFAULT 0,
        unchanged BIGINT NOT NULL DEFAULT 0,
        analysed BIGINT NOT NULL DEFAULT 0,
        superseded BIGINT NOT NULL DEFAULT 0,
        signature {BLOB},
        frame_hash TEXT,
        last_analysis_id BIGINT,
        track TEXT,
        person TEXT,
        command_id BIGINT)",
    "CREATE INDEX watches_due ON watches (removed_ms, next_run_ms)",
    "CREATE TABLE analysis_jobs (
        id {ID},
        watch_id BIGINT NOT NULL REFERENCES watches(id),
        status TEXT NOT NULL,
        photo_hash TEXT NOT NULL,
        frame TEXT NOT NULL,
        created_ms BIGINT NOT NULL,
        attempts BIGINT NOT NULL DEFAULT 0,
        max_attempts BIGINT NOT NULL,
        lease_token TEXT,
        lease_until_ms BIGINT,
        worker TEXT,
        done_ms BIGINT,
        analysis_id BIGINT,
        result TEXT NOT NULL DEFAULT '')",
    "CREATE INDEX analysis_jobs_open ON analysis_jobs (status, id)",
    "CREATE INDEX analysis_jobs_watch ON analysis_jobs (watch_id, status)",
    "ALTER TABLE alerts ADD COLUMN watched TEXT",
    "ALTER TABLE alerts ADD COLUMN verify_plan TEXT",
    "ALTER TABLE alerts ADD COLUMN verify_state TEXT",
    "ALTER TABLE alerts ADD COLUMN climbed BIGINT NOT NULL DEFAULT 0",
];

/// The rooms each robot may file observations into. Robots and rooms that
/// exist when it is applied keep what they had: every robot every room.
const V13: &[&str] = &[
    "CREATE TABLE robot_rooms (
        robot_id BIGINT NOT NULL REFERENCES robots(id),
        room_id BIGINT NOT NULL REFERENCES rooms(id),
        assigned_ms BIGINT NOT NULL,
        assigned_by TEXT NOT NULL,
        PRIMARY KEY (robot_id, room_id))",
    "INSERT INTO robot_rooms (robot_id, room_id, assigned_ms, assigned_by)
        SELECT robots.id, rooms.id, 0, 'upgrade: every robot kept every room' FROM robots CROSS JOIN rooms",
];

/// When a photo's bytes were removed under the retention setting; its row
/// (hash, type, size) stays, so the analyses that name it keep their
/// scene and risks and can say the photo is gone.
const V14: &[&str] = &["ALTER TABLE photos ADD COLUMN removed_ms BIGINT"];

/// Sessions say where and when they were opened, so their owner can tell
/// them apart and end one; an account can wait for its owner to choose a
/// password through a one-time link (its hash and end kept here).
const V15: &[&str] = &[
    "ALTER TABLE sessions ADD COLUMN device TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE sessions ADD COLUMN created_ms BIGINT NOT NULL DEFAULT 0",
    "ALTER TABLE users ADD COLUMN invite_hash TEXT",
    "ALTER TABLE users ADD COLUMN invite_expires_ms BIGINT",
    "CREATE UNIQUE INDEX users_invite ON users (invite_hash)",
];

/// The migrations in order, each applied once (recorded in `mars_migrations`).
pub fn migrations(b: Backend) -> Vec<Vec<String>> {
    let (id, blob) = match b {
        Backend::Sqlite => ("INTEGER PRIMARY KEY AUTOINCREMENT", "BLOB"),
        Backend::Postgres => (
            "BIGINT GENERATED BY DEFAULT AS IDENTITY PRIMARY KEY",
            "BYTEA",
        ),
    };
    let (v7, v8, v9): (&[&str], &[&str], &[&str]) = match b {
        Backend::Sqlite => (&[], V8, &[]),
        Backend::Postgres => (V7_POSTGRES, V8_POSTGRES, V9_POSTGRES),
    };
    [
        V1, V2, V3, V4, V5, V6, v7, v8, v9, V10, V11, V12, V13, V14, V15,
    ]
    .iter()
    .map(|m| {
        m.iter()
            .map(|s| s.replace("{ID}", id).replace("{BLOB}", blob))
            .collect()
    })
    .collect()
}

/// The claim's inner select, up to its lock.
macro_rules! claim_job {
    ($lock:literal) => {
        concat!(
            "UPDATE analysis_jobs SET status = 'leased', lease_token = $2, lease_until_ms = $3,
                attempts = attempts + 1, worker = $4
             WHERE id = (SELECT j.id FROM analysis_jobs j
                WHERE (j.status = 'queued' OR (j.status = 'leased' AND j.lease_until_ms < $1))
                  AND j.attempts < j.max_attempts
                  AND NOT EXISTS (SELECT 1 FROM analysis_jobs l WHERE l.watch_id = j.watch_id
                      AND l.id <> j.id AND l.status = 'leased' AND l.lease_until_ms >= $1)
                ORDER BY j.id LIMIT 1",
            $lock
        )
    };
}

/// What a claim returns.
macro_rules! claim_job_tail {
    () => {
        " RETURNING id, watch_id, photo_hash, frame, created_ms, attempts"
    };
}

/// Claims the oldest analysis job that is queued, or whose lease ran out
/// with attempts left, unless its watch has a job leased now (a
/// viewpoint's frames are analysed one after another, in order); binds
/// `$1` now, `$2` the lease token, `$3` the lease's end, `$4` the worker.
/// PostgreSQL skips rows other workers are claiming.
pub fn claim_job(b: Backend) -> &'static str {
    match b {
        Backend::Sqlite => concat!(claim_job!(""), ")", claim_job_tail!()),
        Backend::Postgres => concat!(
            claim_job!(" FOR UPDATE SKIP LOCKED"),
            ")",
            claim_job_tail!()
        ),
    }
}

/// Serialises migrations of instances starting together (PostgreSQL only).
pub fn migration_lock(b: Backend) -> Option<&'static str> {
    match b {
        Backend::Sqlite => None,
        Backend::Postgres => Some("SELECT pg_advisory_xact_lock(7262777)"),
    }
}

// The queue's stored functions on PostgreSQL, as their migrations made
// them. A migration is history: its text never changes once released, so
// a database made today gets what an older one got then. What they do,
// and how the queue calls them, is in `queue.rs`.

/// The fast lease's function (see `queue.rs`, the fast lease), after its
/// `CREATE` or `CREATE OR REPLACE`. Its parameters, in order: robot, now
/// ms, lease token, lease end ms, the command statuses leased, queued,
/// done, skipped, the plan statuses in progress and queued, the actor,
/// the command status failed, the presented token's hash (NULL for a
/// caller inside the process), and the oldest view of the home a plan's
/// first delivery may have been approved on, ms.
macro_rules! lease_function_v7 {
    () => {
        r#" FUNCTION mars_lease_v7(BIGINT, BIGINT, TEXT, BIGINT, TEXT, TEXT, TEXT, TEXT,
        TEXT, TEXT, TEXT, TEXT, TEXT, BIGINT)
    RETURNS TABLE (tag TEXT, id BIGINT, plan_id TEXT, seq BIGINT, payload TEXT, attempts BIGINT,
        stopped_ms BIGINT, token_ok BIGINT, expired BIGINT, waiting BIGINT)
    LANGUAGE plpgsql AS $lease$
    #variable_conflict use_column
    DECLARE
        r_stopped BIGINT;
        r_out BIGINT;
        r_token BOOLEAN;
        claimed BOOLEAN := FALSE;
    BEGIN
    -- The robot's row lock, and what the robot's row says, in one statement.
    SELECT stopped_ms, out_of_service_ms, ($13 IS NULL OR token_hash = $13)
        INTO r_stopped, r_out, r_token FROM robots WHERE id = $1 FOR UPDATE;
    IF NOT FOUND THEN
        RETURN;
    END IF;
    IF r_token AND r_stopped IS NULL AND r_out IS NULL THEN
    RETURN QUERY WITH claim AS (
    UPDATE commands SET status = $5, attempts = attempts + 1,
        lease_token = $3, lease_until_ms = $4, updated_ms = $2
    WHERE id = (SELECT c.id FROM commands c
        WHERE c.robot_id = $1 AND c.status IN ('queued', 'leased')
          AND (c.status = $6 OR (c.status = $5 AND c.lease_until_ms < $2 AND c.attempts < c.max_attempts))
          AND NOT EXISTS (SELECT 1 FROM commands p WHERE p.plan_id = c.plan_id AND p.seq < c.seq AND p.status NOT IN ($7, $8))
          AND NOT EXISTS (SELECT 1 FROM commands l WHERE l.robot_id = $1 AND l.status = $5 AND l.lease_until_ms >= $2)
        ORDER BY c.id LIMIT 1 FOR UPDATE SKIP LOCKED) AND EXISTS (SELECT 1 FROM robots r WHERE r.id = $1 AND r.stopped_ms IS NULL AND r.out_of_service_ms IS NULL
            AND ($13 IS NULL OR r.token_hash = $13))
      AND (seq > 0 OR attempts > 0 OR NOT EXISTS (
        SELECT 1 FROM plans p JOIN analyses a ON a.id = p.analysis_id
        WHERE p.id = commands.plan_id
          AND (COALESCE(p.accepted_ms, a.created_ms) < $14 OR EXISTS (
            SELECT 1 FROM analyses b
            WHERE a.room_id IS NOT NULL AND b.room_id = a.room_id
              AND b.created_ms > COALESCE(p.accepted_ms, a.created_ms)
              AND COALESCE(b.root_id, b.id) <> COALESCE(a.root_id, a.id)))))
    RETURNING id, plan_id, seq, payload, attempts),
started AS (
    UPDATE plans SET status = $9, updated_ms = $2
    WHERE status = $10 AND id IN (SELECT plan_id FROM claim WHERE attempts = 1)),
logged AS (
    INSERT INTO audit (at_ms, actor, action, subject, detail)
    SELECT $2, $11, 'lease', 'command:' || id, 'attempt ' || attempts FROM claim)
    SELECT 'claim'::TEXT, id::BIGINT, plan_id::TEXT, seq::BIGINT, payload::TEXT, attempts::BIGINT,
        NULL::BIGINT, NULL::BIGINT, NULL::BIGINT, NULL::BIGINT FROM claim;
    claimed := FOUND;
    END IF;
    tag := 'robot';
    id := NULL;
    plan_id := NULL;
    seq := NULL;
    payload := NULL;
    attempts := NULL;
    stopped_ms := r_stopped;
    token_ok := CASE WHEN r_token THEN 1 ELSE 0 END;
    expired := CASE WHEN EXISTS (SELECT 1 FROM commands WHERE robot_id = $1 AND status = $5 AND lease_until_ms < $2 AND attempts >= max_attempts) THEN 1 ELSE 0 END;
    -- Claimed: whether it waits for another command needs no asking.
    waiting := CASE WHEN claimed OR r_out IS NOT NULL THEN 0 WHEN (SELECT c.id FROM commands c
        WHERE c.robot_id = $1 AND c.status IN ('queued', 'leased')
          AND (c.status = $6 OR (c.status = $5 AND c.lease_until_ms < $2 AND c.attempts < c.max_attempts))
          AND NOT EXISTS (SELECT 1 FROM commands p WHERE p.plan_id = c.plan_id AND p.seq < c.seq AND p.status NOT IN ($7, $8))
          AND NOT EXISTS (SELECT 1 FROM commands l WHERE l.robot_id = $1 AND l.status = $5 AND l.lease_until_ms >= $2)
        ORDER BY c.id LIMIT 1) IS NOT NULL THEN 1 ELSE 0 END;
    RETURN NEXT;
    END
    $lease$"#
    };
}

/// The seventh migration (PostgreSQL): the fast lease as a function, one
/// round trip for the robot's row lock and the claim.
const V7_POSTGRES: &[&str] = &[concat!("CREATE", lease_function_v7!())];

/// The eighth migration: the index of commands still to run, by robot in
/// id order. A lease looks for the robot's next command there; before, on
/// PostgreSQL, it walked every command of the database in id order (its
/// generic plan) and, on SQLite, every command of the robot.
const V8: &[&str] = &[ACTIVE_INDEX];

/// The eighth migration on PostgreSQL: the index, and the lease function
/// again, to take it.
const V8_POSTGRES: &[&str] = &[
    ACTIVE_INDEX,
    concat!("CREATE OR REPLACE", lease_function_v7!()),
];

/// The statuses in it are the queue's own (`queue.rs`, `active!`).
const ACTIVE_INDEX: &str =
    "CREATE INDEX commands_active ON commands (robot_id, id) WHERE status IN ('queued', 'leased')";

/// The ninth migration (PostgreSQL): the successful ack as a function. A
/// statement's parts share one snapshot, so two acks joined in one
/// statement could not see each other's writes; each call of a volatile
/// function's statement takes its own, so the queue's batcher joins
/// calls of this. Its parameters, in order: the command status done, now
/// ms, the command, the robot, the lease token, the command statuses
/// leased and skipped, the plan statuses done, queued, in progress and
/// failed, the actor, the presented token's hash.
const V9_POSTGRES: &[&str] = &[
    r#"CREATE FUNCTION mars_ack_v9(TEXT, BIGINT, BIGINT, BIGINT, TEXT, TEXT, TEXT, TEXT,
        TEXT, TEXT, TEXT, TEXT, TEXT)
    RETURNS TABLE (plan_id TEXT)
    LANGUAGE plpgsql AS $ack$
    #variable_conflict use_column
    BEGIN
    RETURN QUERY WITH acked AS (
    UPDATE commands SET status = $1, result = '', updated_ms = $2
    WHERE id = $3 AND robot_id = $4 AND lease_token = $5 AND status = $6
      AND EXISTS (SELECT 1 FROM robots r WHERE r.id = $4 AND ($13 IS NULL OR r.token_hash = $13))
    RETURNING plan_id),
finished AS (
    UPDATE plans SET status = $8, updated_ms = $2
    WHERE status IN ($9, $10, $11) AND id IN (SELECT plan_id FROM acked)
      AND NOT EXISTS (SELECT 1 FROM commands c WHERE c.plan_id = plans.id AND c.id <> $3 AND c.status NOT IN ($1, $7))),
logged AS (
    INSERT INTO audit (at_ms, actor, action, subject, detail)
    SELECT $2, $12, 'ack', 'command:' || $3, $1 FROM acked)
SELECT plan_id FROM acked;
    END
    $ack$"#,
];

/// The enabled accounts with their roles, locked on PostgreSQL so that two
/// administrators disabling each other at once cannot both succeed (SQLite
/// has one writer).
pub fn enabled_accounts(b: Backend) -> &'static str {
    match b {
        Backend::Sqlite => "SELECT id, roles FROM users WHERE disabled_ms IS NULL",
        Backend::Postgres => {
            "SELECT id, roles FROM users WHERE disabled_ms IS NULL ORDER BY id FOR UPDATE"
        }
    }
}

/// Serialises leases of one robot across server instances (PostgreSQL only;
/// SQLite has one writer). Binds: $1 robot.
pub fn lock_robot(b: Backend) -> Option<&'static str> {
    match b {
        Backend::Sqlite => None,
        Backend::Postgres => Some("SELECT id FROM robots WHERE id = $1 FOR UPDATE"),
    }
}

/// Wakes the long polls of a robot on every instance once the transaction
/// commits (PostgreSQL only; SQLite has one instance). Binds: $1 robot id as text.
pub fn notify_robot(b: Backend) -> Option<&'static str> {
    match b {
        Backend::Sqlite => None,
        Backend::Postgres => Some("SELECT pg_notify('mars_robot', $1)"),
    }
}
