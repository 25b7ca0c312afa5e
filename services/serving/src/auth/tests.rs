//! Unit tests of `auth`.

use super::*;

fn caller(name: &str, role: Role) -> Caller {
    Caller {
        name: name.into(),
        role,
    }
}

#[test]
fn tokens_are_kept_hashed_and_each_role_gets_what_it_may() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens.json");
    let ada = add_token(&file, "ada", Role::Operator).unwrap();
    let rex = add_token(&file, "rex", Role::Researcher).unwrap();
    let root = add_token(&file, "root", Role::Admin).unwrap();
    assert!(matches!(
        add_token(&file, "ada", Role::Admin),
        Err(AuthError::Taken(_))
    ));
    let text = std::fs::read_to_string(&file).unwrap();
    for token in [&ada, &rex, &root] {
        assert!(token.starts_with("tdm_") && token.len() == 68);
        assert!(!text.contains(token.as_str()), "a token is stored in clear");
    }
    let guard = Guard::from_file(&file, &[]).unwrap();
    let bearer = |t: &str| format!("Bearer {t}");
    let join = "/tandem.v1.Orchestrator/JoinTrial";
    let start = "/tandem.v1.Orchestrator/StartTrial";
    let delete = "/tandem.v1.Datastore/DeleteTrials";
    let delete_study = "/tandem.v1.Studies/DeleteStudy";
    let publish = "/tandem.v1.ModelRegistry/Publish";
    let promote = "/tandem.v1.ModelRegistry/Promote";
    let rollback = "/tandem.v1.ModelRegistry/Rollback";
    let code = |path: &str, token: Option<&str>| {
        guard
            .check(path, token)
            .map(|_| ())
            .map_err(|d| Status::from(d).code())
    };
    use tonic::Code::{PermissionDenied, Unauthenticated};
    assert_eq!(code(start, None), Err(Unauthenticated));
    assert_eq!(code(start, Some("Bearer tdm_nope")), Err(Unauthenticated));
    assert_eq!(
        code(start, Some(ada.as_str())),
        Err(Unauthenticated),
        "no Bearer prefix"
    );
    assert_eq!(code(join, Some(bearer(&ada).as_str())), Ok(()));
    assert_eq!(code(join, Some(format!("bearer {ada}").as_str())), Ok(()));
    for path in [start, delete, publish, promote, rollback] {
        assert_eq!(
            code(path, Some(bearer(&ada).as_str())),
            Err(PermissionDenied),
            "{path}"
        );
    }
    assert_eq!(code(start, Some(bearer(&rex).as_str())), Ok(()));
    assert_eq!(code(join, Some(bearer(&rex).as_str())), Ok(()));
    assert_eq!(
        code(delete, Some(bearer(&rex).as_str())),
        Err(PermissionDenied)
    );
    for path in [delete_study, publish, promote, rollback] {
        assert_eq!(
            code(path, Some(bearer(&rex).as_str())),
            Err(PermissionDenied),
            "{path}"
        );
    }
    for path in [
        start,
        join,
        delete,
        delete_study,
        publish,
        promote,
        rollback,
    ] {
        assert_eq!(code(path, Some(bearer(&root).as_str())), Ok(()), "{path}");
    }
    assert_eq!(code("/grpc.health.v1.Health/Check", None), Ok(()));
    assert_eq!(
        guard.check(join, Some(bearer(&ada).as_str())).unwrap(),
        Some(caller("ada", Role::Operator))
    );
    assert!(remove_token(&file, "ada").unwrap());
    assert!(!remove_token(&file, "ada").unwrap());
    let guard = Guard::from_file(&file, &[]).unwrap();
    assert!(
        guard.check(join, Some(bearer(&ada).as_str())).is_err(),
        "a removed token still works"
    );
    assert!(Guard::open().check(delete, None).unwrap().is_none());
}

#[test]
fn operators_join_only_their_own_trials() {
    assert!(may_join(Some(&caller("ada", Role::Operator)), "ada").is_ok());
    let e = may_join(Some(&caller("ada", Role::Operator)), "bob").unwrap_err();
    assert_eq!(Status::from(e).code(), tonic::Code::PermissionDenied);
    assert!(may_join(Some(&caller("rex", Role::Researcher)), "bob").is_ok());
    assert!(may_join(None, "bob").is_ok());
}

#[test]
fn open_servers_are_refused_off_loopback_unless_told() {
    let lan: SocketAddr = "0.0.0.0:50051".parse().unwrap();
    let local: SocketAddr = "127.0.0.1:50051".parse().unwrap();
    assert!(refuse_open(local, &Guard::open(), false).is_ok());
    assert!(
        refuse_open(lan, &Guard::open(), false)
            .unwrap_err()
            .contains("--tokens")
    );
    assert!(refuse_open(lan, &Guard::open(), true).is_ok());
    let dir = tempfile::tempdir().unwrap();
    let guarded = Guard::from_file(&dir.path().join("none.json"), &[]).unwrap();
    assert!(refuse_open(lan, &guarded, false).is_ok());
}

#[test]
fn bad_token_files_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t.json");
    std::fs::write(
        &file,
        r#"{"tokens": [{"name": "a", "role": "admin", "sha256": "xyz"}]}"#,
    )
    .unwrap();
    assert!(
        Guard::from_file(&file, &[])
            .unwrap_err()
            .to_string()
            .contains("64 hex")
    );
    std::fs::write(
        &file,
        r#"{"tokens": [{"name": "a", "role": "god", "sha256": "00"}]}"#,
    )
    .unwrap();
    assert!(matches!(
        Guard::from_file(&file, &[]),
        Err(AuthError::Invalid { .. })
    ));
    assert!("god".parse::<Role>().is_err());
}
