//! What the server's benches share: a fresh store per backend and percentiles.

// Each bench uses a part of it.
#![allow(dead_code)]

use mars_storage::Store;
use serde_json::{Value, json};

#[path = "../../../tests/support/skip.rs"]
pub mod skip;

/// The bench user's password.
pub const PASSWORD: &str = "correct horse battery";

/// The `p` quantile (0 to 1) of `v`, sorting it; NaN when empty.
pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v[i]
}

/// A fresh store: a new SQLite file, or a new database on the PostgreSQL
/// at `MARS_TEST_POSTGRES` (`None`, said as a skip, when it is not
/// reachable; a failure under `MARS_REQUIRE_POSTGRES=1` or CI).
pub async fn fresh(backend: &str, tag: &str) -> Option<Store> {
    match backend {
        "sqlite" => {
            let file =
                std::env::temp_dir().join(format!("mars-bench-{tag}-{}.db", std::process::id()));
            let _ = std::fs::remove_file(&file);
            match Store::connect(&format!("sqlite://{}", file.display())).await {
                Ok(s) => Some(s),
                Err(e) => panic!("a SQLite file at {}: {e}", file.display()),
            }
        }
        _ => {
            let admin = std::env::var("MARS_TEST_POSTGRES")
                .unwrap_or_else(|_| "postgres://mars:mars@localhost/mars_test".into());
            let a = match Store::connect(&admin).await {
                Ok(a) => a,
                Err(e) => {
                    skip::skip_unless_required(
                        "MARS_REQUIRE_POSTGRES",
                        &format!("PostgreSQL not reachable at {admin} ({e})"),
                    );
                    return None;
                }
            };
            let db = format!("marsq_bench_{tag}_{}", std::process::id());
            sqlx::query(&format!("DROP DATABASE IF EXISTS {db}"))
                .execute(a.pool())
                .await
                .ok()?;
            sqlx::query(&format!("CREATE DATABASE {db}"))
                .execute(a.pool())
                .await
                .ok()?;
            let url = format!("{}/{db}", &admin[..admin.rfind('/')?]);
            Store::connect(&url).await.ok()
        }
    }
}

/// Signs the bench user in over HTTP: the session cookie and the CSRF token.
pub async fn sign_in(http: &reqwest::Client, base: &str) -> anyhow::Result<(String, String)> {
    let login = http
        .post(format!("{base}/api/v1/auth/login"))
        .json(&json!({ "username": "bench", "password": PASSWORD }))
        .send()
        .await?;
    let cookie = login
        .headers()
        .get("set-cookie")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .unwrap_or_default()
        .to_owned();
    let csrf = login.json::<Value>().await?["csrf_token"]
        .as_str()
        .unwrap_or_default()
        .to_owned();
    Ok((cookie, csrf))
}
