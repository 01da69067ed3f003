//! A database made before robots had rooms, opened by this version: every
//! robot keeps filing into every room it could, and what comes after is
//! assigned. Against SQLite always and PostgreSQL when it is reachable (see
//! `queue.rs` for how).

use mars_storage::Store;
use mars_storage::testing::stores_with_urls;

#[tokio::test]
async fn robots_of_an_older_database_keep_their_rooms_and_new_ones_get_none() {
    for (name, url, s) in stores_with_urls().await {
        let (old, _) = s.register_robot("rover").await.expect("robot");
        let hall = s.create_room("hall", "test").await.expect("room").id;
        // As the database was before robots had rooms.
        for stmt in [
            "DROP TABLE robot_rooms",
            "DELETE FROM mars_migrations WHERE version = 13",
        ] {
            sqlx::query(stmt).execute(s.pool()).await.expect(stmt);
        }
        let upgraded = Store::connect(&url).await.expect("opened again");
        assert!(
            upgraded.robot_files_into(old, hall).await.expect("rooms"),
            "{name}: the robot keeps the room it could file into"
        );
        let (new, _) = upgraded.register_robot("scout").await.expect("robot");
        assert!(
            !upgraded.robot_files_into(new, hall).await.expect("rooms"),
            "{name}: a robot registered after is assigned no room"
        );
        let kitchen = upgraded
            .create_room("kitchen", "test")
            .await
            .expect("room")
            .id;
        assert!(
            !upgraded
                .robot_files_into(old, kitchen)
                .await
                .expect("rooms"),
            "{name}: a room made after is nobody's until assigned"
        );
    }
}
