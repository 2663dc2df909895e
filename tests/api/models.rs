//! The model registry: `POST /models` (XML and JSON), `GET /models` (built-ins first, cursor pages),
//! `GET /models/{id}` and `…/urdf`, `DELETE /models/{id}`; every error path, restart, the 409 while a spec names
//! the model, and the registry's resolver (one parse).

use serde_json::{Value, json};

use crate::helpers::{Options, TestApp, assert_problem, spawn_app, spawn_app_with};

/// A two-link arm with a fixed tool link: 2 actuated joints, 1 fixed, 4 links.
fn two_link(name: &str) -> String {
    format!(
        r#"<?xml version="1.0"?>
<robot name="{name}">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0 0 0.2"/><mass value="1.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0 0 0.15"/><mass value="0.75"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="tool">
    <inertial><mass value="0.25"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="40" velocity="3"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="l2"/><child link="tool"/><origin xyz="0 0 0.3"/>
  </joint>
</robot>
"#
    )
}

/// A serial chain of `n` revolute joints.
fn chain(n: usize) -> String {
    let mut s = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
    for i in 1..=n {
        s.push_str(&format!(
            "<link name=\"l{i}\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" \
             iyz=\"0\" izz=\"0.01\"/></inertial></link><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/>\
             <child link=\"l{i}\"/><origin xyz=\"0 0 0.1\"/><axis xyz=\"0 1 0\"/><limit lower=\"-1\" upper=\"1\" \
             effort=\"10\" velocity=\"1\"/></joint>",
            i - 1
        ));
    }
    s.push_str("</robot>");
    s
}

async fn post_xml(app: &TestApp, text: &str) -> reqwest::Response {
    app.client
        .post(app.url("/models"))
        .header("content-type", "application/xml")
        .body(text.to_owned())
        .send()
        .await
        .expect("request")
}

async fn post_json(app: &TestApp, body: &Value) -> reqwest::Response {
    app.client.post(app.url("/models")).json(body).send().await.expect("request")
}

async fn created(res: reqwest::Response, status: u16) -> Value {
    assert_eq!(res.status().as_u16(), status);
    let loc = res.headers().get("location").and_then(|v| v.to_str().ok()).map(str::to_owned);
    let model: Value = res.json().await.expect("json");
    assert_eq!(loc.as_deref(), model["links"]["self"].as_str(), "{model}");
    model
}

fn id(model: &Value) -> String {
    model["id"].as_str().expect("id").to_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_uploaded_urdf_is_summarised_listed_after_the_builtins_and_read_back() {
    let app = spawn_app().await;
    let text = two_link("arm2");
    let model = created(post_xml(&app, &text).await, 201).await;
    assert_eq!(model["name"], "arm2", "an XML upload is named by <robot name>");
    assert_eq!(model["builtin"], false);
    assert!(model["created_at"].is_string());
    let s = &model["summary"];
    assert_eq!(s["robot"], "arm2");
    assert_eq!(s["link_count"], 4);
    assert_eq!(s["fixed_joints"], 1);
    assert!((s["total_mass"].as_f64().expect("mass") - 2.5).abs() < 1e-12, "{s}");
    let joints = s["joints"].as_array().expect("joints");
    assert_eq!(joints.len(), 2);
    assert_eq!(
        joints[0],
        json!({"name": "shoulder", "type": "revolute", "lower": -1.5, "upper": 1.5, "effort": 40.0,
               "velocity": 3.0, "parent": "base", "child": "l1", "mass": 1.5})
    );
    assert_eq!(joints[1]["type"], "continuous");
    assert!(joints[1]["lower"].is_null() && joints[1]["effort"].is_null());
    // The elbow moves l2 and the tool fixed to it.
    assert!((joints[1]["mass"].as_f64().expect("mass") - 1.0).abs() < 1e-12, "{}", joints[1]);

    let (status, got) = app.get_json(&format!("/models/{}", id(&model))).await;
    assert_eq!(status, 200);
    assert_eq!(got, model);
    let urdf = app.get_text(&format!("/models/{}/urdf", id(&model))).await;
    assert_eq!(urdf, text, "the URDF is kept as uploaded");

    let (status, list) = app.get_json("/models").await;
    assert_eq!(status, 200);
    let ids: Vec<&str> = list["items"].as_array().expect("items").iter().filter_map(|m| m["id"].as_str()).collect();
    assert_eq!(ids, ["double_pendulum", "ur5", "panda", "paper_arm", id(&model).as_str()]);
    assert!(list["next_cursor"].is_null());
    let (_, ur5) = app.get_json("/models/ur5").await;
    assert_eq!(ur5["builtin"], true);
    assert!(ur5["created_at"].is_null());
    assert_eq!(ur5["summary"]["joints"].as_array().map(Vec::len), Some(6));
    assert!(app.get_text("/models/panda/urdf").await.contains("panda_joint7"));

    // The registry resolves the id for specs and workers, parsing it once.
    let models = app.state.jobs.models().clone();
    let name = id(&model);
    let joints = tokio::task::spawn_blocking(move || {
        use foftsim::models::ModelSource as _;
        let a = models.resolve(&name).expect("resolves");
        let b = models.resolve(&name).expect("resolves");
        assert!(std::sync::Arc::ptr_eq(&a, &b));
        assert_eq!(models.parses(), 1);
        a.joints(&[]).expect("joints").into_iter().map(|j| j.name).collect::<Vec<_>>()
    })
    .await
    .expect("join");
    assert_eq!(joints, ["shoulder", "elbow"]);
}

/// The summary says which joints a run locks when its spec does not say (`robot.locked` absent): the Panda's
/// fingers, none for the others; the dashboard shows these, and they are the resolver's (a run's joints are the
/// summary's joints without them).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_summary_names_the_joints_locked_by_default_and_their_values() {
    let app = spawn_app().await;
    let uploaded = created(post_xml(&app, &two_link("arm2")).await, 201).await;
    assert_eq!(uploaded["summary"]["locked"], json!([]));
    let (_, panda) = app.get_json("/models/panda").await;
    assert_eq!(
        panda["summary"]["locked"],
        json!([{"joint": "panda_finger_joint1", "value": 0.02}, {"joint": "panda_finger_joint2", "value": 0.02}])
    );
    let (_, list) = app.get_json("/models").await;
    let items = list["items"].as_array().expect("items");
    assert_eq!(items.len(), 5);
    for m in items {
        let name = m["id"].as_str().expect("id").to_owned();
        let summary = m["summary"].clone();
        let locked: Vec<(String, f64)> = summary["locked"]
            .as_array()
            .unwrap_or_else(|| panic!("{name}: no `locked` in {summary}"))
            .iter()
            .map(|l| (l["joint"].as_str().expect("joint").to_owned(), l["value"].as_f64().expect("value")))
            .collect();
        assert_eq!(locked.is_empty(), name != "panda", "{name}: {locked:?}");
        let all: Vec<String> = summary["joints"]
            .as_array()
            .expect("joints")
            .iter()
            .map(|j| j["name"].as_str().expect("n").into())
            .collect();
        let free: Vec<String> = all.iter().filter(|j| !locked.iter().any(|(l, _)| l == *j)).cloned().collect();
        let models = app.state.jobs.models().clone();
        let (resolved_locks, run_joints) = tokio::task::spawn_blocking(move || {
            use foftsim::models::ModelSource as _;
            let spec = foftsim::spec::ExperimentSpec { model: Some(name.clone()), ..Default::default() };
            let resolved =
                foftsim::models::Chain(models.clone(), foftsim::models::Builtins).resolve(&name).expect("resolves");
            (
                resolved.default_locked.clone(),
                spec.joint_names(&foftsim::models::Chain(models, foftsim::models::Builtins)),
            )
        })
        .await
        .expect("join");
        assert_eq!(locked, resolved_locks, "the summary's locks are the resolver's");
        assert_eq!(run_joints, Some(free), "a run's joints are the summary's without the locked ones");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_text_and_name_is_the_same_model_and_pages_follow_the_cursor() {
    let app = spawn_app().await;
    let text = two_link("arm2");
    let a = created(post_json(&app, &json!({"name": "mine", "urdf": text})).await, 201).await;
    assert_eq!(a["name"], "mine");
    let again = created(post_json(&app, &json!({"name": "mine", "urdf": text})).await, 200).await;
    assert_eq!(again, a, "a repeated upload answers the first model");
    let b = created(post_json(&app, &json!({"urdf": text})).await, 201).await;
    assert_eq!(b["name"], "arm2");
    assert_ne!(id(&b), id(&a));
    assert_eq!(b["sha256"], a["sha256"]);
    let c = created(post_json(&app, &json!({"name": null, "urdf": chain(3)})).await, 201).await;

    // Pages of 3: three built-ins; the fourth and the first upload; the last two.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let path = match &cursor {
            Some(c) => format!("/models?limit=3&cursor={c}"),
            None => "/models?limit=3".into(),
        };
        let (status, page) = app.get_json(&path).await;
        assert_eq!(status, 200, "{page}");
        pages += 1;
        seen.extend(page["items"].as_array().expect("items").iter().map(id));
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => break,
        }
    }
    assert_eq!(pages, 3);
    assert_eq!(seen, ["double_pendulum", "ur5", "panda", "paper_arm", &id(&a), &id(&b), &id(&c)]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_refusal_is_a_problem_naming_what_is_wrong() {
    let app = spawn_app().await;
    // Bad URDF: the element and its line.
    let bad = two_link("r").replace("type=\"continuous\"", "type=\"ball\"");
    let p = assert_problem(post_xml(&app, &bad).await, 422).await;
    assert_eq!(p["type"], "urn:foftsim:problem:invalid-model");
    assert_eq!(p["errors"][0]["pointer"], "");
    let msg = p["errors"][0]["message"].as_str().expect("message");
    assert!(msg.contains("<joint name=\"elbow\"> (line 17)") && msg.contains("unknown joint type \"ball\""), "{msg}");
    // An XML body has no JSON pointer: the detail names the element and its line, not `/: …`.
    assert_eq!(p["detail"].as_str(), Some(msg), "{p}");
    assert!(msg.starts_with("<joint name=\"elbow\"> (line 17)"), "{msg}");
    let p = assert_problem(post_json(&app, &json!({"urdf": "<robot"})).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/urdf");
    assert!(p["detail"].as_str().is_some_and(|d| d.starts_with("/urdf: ") && d.contains("not XML")), "{p}");
    let p = assert_problem(post_xml(&app, "<robot").await, 422).await;
    let d = p["detail"].as_str().expect("detail");
    assert!(d.contains("not XML") && !d.starts_with('/'), "{p}");
    let no_inertial = two_link("r").replace(
        "<inertial><origin xyz=\"0 0 0.15\"/><mass value=\"0.75\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.001\"/></inertial>",
        "",
    );
    let p = assert_problem(post_xml(&app, &no_inertial).await, 422).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("<link name=\"l2\"> (line 7)")), "{p}");
    let p = assert_problem(post_xml(&app, &chain(65)).await, 422).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("65 actuated joints; at most 64")), "{p}");
    assert_eq!(
        created(post_xml(&app, &chain(64)).await, 201).await["summary"]["joints"].as_array().map(Vec::len),
        Some(64)
    );
    let p = assert_problem(
        app.client
            .post(app.url("/models"))
            .header("content-type", "application/xml")
            .body(vec![0xff, 0xfe, b'<'])
            .send()
            .await
            .expect("request"),
        422,
    )
    .await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("UTF-8")), "{p}");

    // The JSON form, field by field.
    let cases = [
        (json!({}), "/urdf", "is required"),
        (json!({"urdf": 5}), "/urdf", "must be a string"),
        (json!({"urdf": two_link("r"), "name": 5}), "/name", "must be a string or null"),
        (json!({"urdf": two_link("r"), "name": "  "}), "/name", "must be 1 to 200 characters"),
        (json!({"urdf": two_link("r"), "name": "x".repeat(201)}), "/name", "got 201"),
        (json!({"urdf": two_link("r"), "mesh": "a.stl"}), "/mesh", "unknown field; allowed: name, urdf"),
        (json!([1]), "", "must be an object"),
    ];
    for (body, pointer, words) in cases {
        let p = assert_problem(post_json(&app, &body).await, 422).await;
        assert_eq!(p["errors"][0]["pointer"], pointer, "{body} → {p}");
        assert!(p["errors"][0]["message"].as_str().is_some_and(|m| m.contains(words)), "{body} → {p}");
    }
    let res = app
        .client
        .post(app.url("/models"))
        .header("content-type", "application/json")
        .body("{\"urdf\": ")
        .send()
        .await
        .expect("request");
    let p = assert_problem(res, 400).await;
    assert_eq!(p["type"], "urn:foftsim:problem:malformed-json");
    let res =
        app.client.post(app.url("/models")).header("content-type", "text/plain").body("x").send().await.expect("req");
    let p = assert_problem(res, 415).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("application/xml")), "{p}");
    let res = app.client.post(app.url("/models")).body("x").send().await.expect("request");
    assert_problem(res, 415).await;
    // Over 512 KiB of URDF (within the 1 MiB body limit): 413 naming the limit.
    let huge = format!("{}<!--{}-->", two_link("r"), "x".repeat(512 * 1024));
    let p = assert_problem(post_xml(&app, &huge).await, 413).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("524288")), "{p}");
    // The JSON form: the `urdf` string is checked for its length (characters, as the schema's maxLength), a 422.
    let p = assert_problem(post_json(&app, &json!({"urdf": "a".repeat(512 * 1024 + 1)})).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/urdf", "{p}");
    assert!(p["errors"][0]["message"].as_str().is_some_and(|m| m.contains("at most 524288 characters")), "{p}");

    // Reads and deletes of what does not exist; built-ins stay.
    let p = assert_problem(app.client.get(app.url("/models/ur10")).send().await.expect("req"), 404).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("ur5") && d.contains("ur10")), "{p}");
    let missing = uuid::Uuid::now_v7();
    assert_problem(app.client.get(app.url(&format!("/models/{missing}"))).send().await.expect("req"), 404).await;
    assert_problem(app.client.get(app.url(&format!("/models/{missing}/urdf"))).send().await.expect("req"), 404).await;
    assert_problem(app.client.delete(app.url(&format!("/models/{missing}"))).send().await.expect("req"), 404).await;
    let p = assert_problem(app.client.delete(app.url("/models/ur5")).send().await.expect("req"), 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:builtin-model");
    assert_eq!(app.get_json("/models/ur5").await.0, 200);
    for q in ["limit=0", "limit=101", "limit=x", "cursor=nope"] {
        let p = assert_problem(app.client.get(app.url(&format!("/models?{q}"))).send().await.expect("req"), 400).await;
        assert!(p["detail"].is_string(), "{q}");
    }
    // Only the 64-joint chain was stored.
    let (_, list) = app.get_json("/models").await;
    assert_eq!(list["items"].as_array().map(Vec::len), Some(5));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutations_need_the_token_when_one_is_set() {
    let app = spawn_app_with(Options { api_token: Some("s3cret".into()), ..Options::default() }).await;
    assert_problem(post_xml(&app, &two_link("r")).await, 401).await;
    let res = app
        .client
        .post(app.url("/models"))
        .bearer_auth("s3cret")
        .header("content-type", "application/xml")
        .body(two_link("r"))
        .send()
        .await
        .expect("request");
    let model = created(res, 201).await;
    let url = app.url(&format!("/models/{}", id(&model)));
    assert_problem(app.client.delete(&url).send().await.expect("req"), 401).await;
    assert_eq!(app.client.delete(&url).bearer_auth("s3cret").send().await.expect("req").status(), 204);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_model_survives_a_restart_and_is_not_deleted_while_a_spec_names_it() {
    let app = spawn_app().await;
    let model = created(post_xml(&app, &two_link("arm2")).await, 201).await;
    let model_id = id(&model);
    let dir = app.stop().await;

    let app = spawn_app_with(Options { dir: Some(dir), ..Options::default() }).await;
    let (status, got) = app.get_json(&format!("/models/{model_id}")).await;
    assert_eq!(status, 200);
    assert_eq!(got, model, "the restart keeps the model and its summary");

    // An experiment that names the model, finished: it still holds the model (its result stays reproducible).
    let store = app.sqlite().clone();
    let exp = foftsim::store::NewExperiment {
        id: uuid::Uuid::now_v7(),
        name: None,
        controller: "foftntsm".into(),
        spec: json!({"model": model_id}).to_string(),
        idempotency_key: None,
        request_hash: None,
        created_at: foftsim::store::now(),
    };
    store.insert_experiment(&exp).await.expect("insert");
    sqlx::query("UPDATE experiments SET status = 'succeeded' WHERE id = ?")
        .bind(exp.id.to_string())
        .execute(store.pool())
        .await
        .expect("update");
    let url = app.url(&format!("/models/{model_id}"));
    let p = assert_problem(app.client.delete(&url).send().await.expect("req"), 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:model-in-use");
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("1 experiment(s) and 0 study(ies)")), "{p}");
    let res = app.client.delete(app.url(&format!("/experiments/{}", exp.id))).send().await.expect("req");
    assert_eq!(res.status(), 204);

    // A study whose base names it.
    let study = uuid::Uuid::now_v7();
    let spec = json!({"base": {"model": model_id}, "variants": [{"name": "a"}]}).to_string();
    store.insert_study(study, None, &spec, 1, foftsim::store::now()).await.expect("insert study");
    let p = assert_problem(app.client.delete(&url).send().await.expect("req"), 409).await;
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("0 experiment(s) and 1 study(ies)")), "{p}");
    sqlx::query("DELETE FROM studies").execute(store.pool()).await.expect("delete");

    assert_eq!(app.client.delete(&url).send().await.expect("req").status(), 204);
    assert_eq!(app.get_json(&format!("/models/{model_id}")).await.0, 404);
    let models = app.state.jobs.models().clone();
    let gone = tokio::task::spawn_blocking(move || {
        use foftsim::models::ModelSource as _;
        models.resolve(&model_id).map(|_| ())
    })
    .await
    .expect("join");
    assert!(matches!(gone, Err(foftsim::models::ModelError::NotFound { .. })), "{gone:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_experiment_runs_on_an_uploaded_model_which_then_cannot_be_deleted() {
    let app = spawn_app().await;
    let model = created(post_xml(&app, &two_link("arm2")).await, 201).await;
    let model_id = id(&model);
    let spec = json!({"name": "on arm2", "model": model_id, "solver": {"duration": 0.3},
                      "metrics": {"transient_time": 0.1}, "robot": {"torque_limit": "urdf"}});
    let exp = app.submit_ok(&spec).await;
    let exp_id = crate::helpers::id_of(&exp);
    assert_eq!(exp["spec"]["model"], model_id.as_str());
    assert_eq!(app.drain().await, 1);
    let done = app.experiment(&exp_id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["metrics"]["joints"], json!(["shoulder", "elbow"]));

    let url = app.url(&format!("/models/{model_id}"));
    let p = assert_problem(app.client.delete(&url).send().await.expect("req"), 409).await;
    assert_eq!(p["type"], "urn:foftsim:problem:model-in-use");
    assert_eq!(app.client.delete(app.url(&format!("/experiments/{exp_id}"))).send().await.expect("req").status(), 204);
    assert_eq!(app.client.delete(&url).send().await.expect("req").status(), 204);
    // Once deleted, a spec cannot name it: the registry forgot the parsed model.
    let p = assert_problem(app.submit(&spec).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/model", "{p}");
    // A well-formed id that names nothing, and a bad URDF stored before a restart cannot exist: 422 at /model.
    let p = assert_problem(app.submit(&json!({"model": uuid::Uuid::now_v7().to_string()})).await, 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/model", "{p}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_runs_on_an_uploaded_model_and_its_routes_plan_it_again() {
    let app = spawn_app().await;
    let model = created(post_xml(&app, &two_link("arm2")).await, 201).await;
    let model_id = id(&model);
    let body = json!({
        "base": {"model": model_id, "solver": {"duration": 0.3}, "metrics": {"transient_time": 0.1}},
        "variants": [{"name": "foftntsm", "set": {"/controller": {"type": "foftntsm"}}},
                     {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}],
    });
    let res = app.client.post(app.url("/studies")).json(&body).send().await.expect("request");
    assert_eq!(res.status(), 202, "{}", res.text().await.unwrap_or_default());
    let study: Value = res.json().await.expect("json");
    let sid = study["id"].as_str().expect("id").to_owned();
    assert_eq!(app.drain().await, 2);
    let (code, s) = app.get_json(&format!("/studies/{sid}")).await;
    assert_eq!(code, 200);
    assert_eq!(s["status"], "succeeded", "{s}");
    // The routes that re-plan the stored study resolve the uploaded model too.
    let (code, runs) = app.get_json(&format!("/studies/{sid}/runs")).await;
    assert_eq!(code, 200, "{runs}");
    assert_eq!(runs["items"].as_array().map(Vec::len), Some(2));
    let (code, bands) = app.get_json(&format!("/studies/{sid}/bands?variant=ftsmc")).await;
    assert_eq!(code, 200, "{bands}");
    // A study naming an id that is not a model is refused at its base.
    let mut bad = body.clone();
    bad["base"]["model"] = json!(uuid::Uuid::now_v7().to_string());
    let p = assert_problem(app.client.post(app.url("/studies")).json(&bad).send().await.expect("req"), 422).await;
    assert_eq!(p["errors"][0]["pointer"], "/base/model", "{p}");
}
