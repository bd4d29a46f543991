//! `/api/v1/presets…`: the washouts and platforms a session can name.

use axum::Json;
use motion_cueing::presets::{self, PresetKind};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::problem::{ApiPath, Problem};

/// A preset in the list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PresetJson {
    /// `cueing` or `platform`.
    pub kind: String,
    /// The name a session gives.
    pub name: String,
    /// Its one-line description and source.
    pub description: String,
}

/// One preset with its TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PresetDetail {
    /// What the list shows.
    #[serde(flatten)]
    pub preset: PresetJson,
    /// The whole configuration, TOML (save, edit and send back as `toml`).
    pub toml: String,
}

fn json(p: &presets::Preset) -> PresetJson {
    PresetJson {
        kind: p.kind.name().to_owned(),
        name: p.name.to_owned(),
        description: p.description().to_owned(),
    }
}

/// Every preset.
#[utoipa::path(get, path = "/presets", operation_id = "listPresets", tag = "presets", responses((status = 200, body = Vec<PresetJson>)))]
pub async fn list() -> Json<Vec<PresetJson>> {
    Json(presets::all().iter().map(json).collect())
}

/// One preset, with its TOML.
#[utoipa::path(get, path = "/presets/{kind}/{name}", operation_id = "showPreset", tag = "presets",
    params(("kind" = String, Path, description = "`cueing` or `platform`"), ("name" = String, Path, description = "Preset name")),
    responses((status = 200, body = PresetDetail), (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn show(
    ApiPath((kind, name)): ApiPath<(String, String)>,
) -> Result<Json<PresetDetail>, Problem> {
    let kind = match kind.as_str() {
        "cueing" => PresetKind::Cueing,
        "platform" => PresetKind::Platform,
        other => {
            return Err(Problem::bad_request(format!(
                "path parameter kind = `{other}` is not `cueing` or `platform`"
            )));
        }
    };
    let preset = presets::find(kind, &name).ok_or_else(|| {
        Problem::not_found(format!(
            "no {} preset named `{name}` (GET /api/v1/presets lists them)",
            kind.name()
        ))
    })?;
    Ok(Json(PresetDetail {
        preset: json(preset),
        toml: preset.toml.to_owned(),
    }))
}
