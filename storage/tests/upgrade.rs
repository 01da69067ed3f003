//! Databases of older versions opened by this one: one made by the first
//! version and filled as it was used is upgraded through every migration to
//! today's schema and keeps its robot, its queued command and its audit
//! log; one made before robots had rooms keeps every robot filing into
//! every room it could, and what comes after is assigned. Against SQLite
//! always and PostgreSQL when it is reachable (see `queue.rs` for how).

use mars_storage::Actor;
use mars_storage::Store;
use mars_storage::robots::Token;
use mars_storage::testing::{empty_databases, migrated_to, migration_count, stores_with_urls};
use sha2::{Digest, Sha256};

/// Every table's columns (name, type, whether NOT NULL) and every index's
/// name, sorted: the schema as the database reports it.
async fn schema(s: &Store, backend: &str) -> (Vec<(String, String, String, i64)>, Vec<String>) {
    let (columns, indexes) = if backend == "sqlite" {
        (
            "SELECT m.name, p.name, p.type, p.\"notnull\" FROM sqlite_master m
             JOIN pragma_table_info(m.name) p WHERE m.type = 'table' ORDER BY 1, 2",
            "SELECT name FROM sqlite_master WHERE type = 'index' ORDER BY 1",
        )
    } else {
        (
            "SELECT table_name::text, column_name::text, data_type::text,
                    CASE WHEN is_nullable = 'NO' THEN 1 ELSE 0 END::bigint
             FROM information_schema.columns WHERE table_schema = 'public' ORDER BY 1, 2",
            "SELECT indexname::text FROM pg_indexes WHERE schemaname = 'public' ORDER BY 1",
        )
    };
    let columns = sqlx::query_as(columns)
        .fetch_all(s.pool())
        .await
        .expect("columns");
    let indexes: Vec<(String,)> = sqlx::query_as(indexes)
        .fetch_all(s.pool())
        .await
        .expect("indexes");
    (columns, indexes.into_iter().map(|(n,)| n).collect())
}

#[tokio::test]
async fn a_database_of_the_first_version_in_use_upgrades_to_todays_schema_and_keeps_its_data() {
    let fresh = empty_databases().await;
    for ((name, url), (_, fresh_url)) in empty_databases().await.into_iter().zip(fresh) {
        // The first version's database, in use: a robot with its token, a
        // command queued for it, an approval in the audit log.
        let old = migrated_to(&url, 1).await;
        let token = "mars_first_version_robot_token";
        let hash = hex::encode(Sha256::digest(token.as_bytes()));
        for (stmt, text) in [
            ("INSERT INTO robots (name, token_hash, created_ms) VALUES ($1, $2, 1)", ["rover", &hash]),
            (
                "INSERT INTO commands (plan_id, robot_id, seq, payload, status, max_attempts, updated_ms)
                 VALUES ($1, 1, 0, $2, 'queued', 3, 1)",
                ["plan-1", r#"{"kind":"wait","seconds":1}"#],
            ),
            (
                "INSERT INTO audit (at_ms, actor, action, subject, detail) VALUES (1, 'carol', 'approve', $1, $2)",
                ["plan:plan-1", "approved before the upgrade"],
            ),
        ] {
            sqlx::query(stmt)
                .bind(text[0])
                .bind(text[1])
                .execute(&old)
                .await
                .unwrap_or_else(|e| panic!("{name}: {stmt}: {e}"));
        }
        old.close().await;

        let upgraded = Store::connect(&url).await.unwrap_or_else(|e| {
            panic!(
                "{name}: upgrading through {} migrations: {e}",
                migration_count()
            )
        });
        let robot = upgraded
            .robots()
            .authenticate_robot(&Token::from_presented(token))
            .await
            .expect("robot")
            .unwrap_or_else(|| panic!("{name}: the robot's token still works"));
        let robots = upgraded.robots().list(60_000).await.expect("robots");
        let rover = robots
            .iter()
            .find(|r| r.id == robot.0)
            .unwrap_or_else(|| panic!("{name}: {robots:?}"));
        assert_eq!((rover.name.as_str(), rover.queued), ("rover", 1), "{name}");
        let audit = upgraded.audit_log().await.expect("audit");
        assert!(
            audit.iter().any(|a| a.subject.to_string() == "plan:plan-1"
                && a.detail == "approved before the upgrade"),
            "{name}: {audit:?}"
        );
        let today = Store::connect(&fresh_url).await.expect("fresh");
        assert_eq!(
            schema(&upgraded, &name).await,
            schema(&today, &name).await,
            "{name}: the upgraded schema is a fresh database's"
        );
    }
}

#[tokio::test]
async fn robots_of_an_older_database_keep_their_rooms_and_new_ones_get_none() {
    for (name, url, s) in stores_with_urls().await {
        let (old, _) = s.robots().register_robot("rover").await.expect("robot");
        let hall = s
            .rooms()
            .create_room("hall", &Actor::from("test"))
            .await
            .expect("room")
            .id;
        // As the database was before robots had rooms.
        for stmt in [
            "DROP TABLE robot_rooms",
            "DELETE FROM mars_migrations WHERE version = 13",
        ] {
            sqlx::query(stmt).execute(s.pool()).await.expect(stmt);
        }
        let upgraded = Store::connect(&url).await.expect("opened again");
        assert!(
            upgraded
                .robots()
                .robot_files_into(old, hall)
                .await
                .expect("rooms"),
            "{name}: the robot keeps the room it could file into"
        );
        let (new, _) = upgraded
            .robots()
            .register_robot("scout")
            .await
            .expect("robot");
        assert!(
            !upgraded
                .robots()
                .robot_files_into(new, hall)
                .await
                .expect("rooms"),
            "{name}: a robot registered after is assigned no room"
        );
        let kitchen = upgraded
            .rooms()
            .create_room("kitchen", &Actor::from("test"))
            .await
            .expect("room")
            .id;
        assert!(
            !upgraded
                .robots()
                .robot_files_into(old, kitchen)
                .await
                .expect("rooms"),
            "{name}: a room made after is nobody's until assigned"
        );
    }
}
