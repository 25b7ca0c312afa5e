//! Conversions between the environment's types and their wire forms, in one
//! place for every service and client.

use tandem_env::GridConfig;
use tandem_env::human::Preset;

use crate::v1;

/// The wire form of a grid configuration, every field set.
pub fn grid_to_wire(g: &GridConfig) -> v1::GridConfig {
    v1::GridConfig {
        n_c: Some(u32::from(g.n_c)),
        n_r: Some(u32::from(g.n_r)),
        p_max: Some(u32::from(g.p_max)),
        wrap: Some(g.wrap),
        max_steps: Some(g.max_steps),
    }
}

/// The wire enum of a simulated human preset.
pub fn preset_to_wire(p: Preset) -> v1::HumanPreset {
    match p {
        Preset::Expert => v1::HumanPreset::Expert,
        Preset::LeastNoisy => v1::HumanPreset::LeastNoisy,
        Preset::Medium => v1::HumanPreset::Medium,
        Preset::Random => v1::HumanPreset::Random,
    }
}

/// The preset of a wire value; `None` for UNSPECIFIED or a value outside
/// the enum.
pub fn preset_from_wire(value: i32) -> Option<Preset> {
    match v1::HumanPreset::try_from(value).ok()? {
        v1::HumanPreset::Expert => Some(Preset::Expert),
        v1::HumanPreset::LeastNoisy => Some(Preset::LeastNoisy),
        v1::HumanPreset::Medium => Some(Preset::Medium),
        v1::HumanPreset::Random => Some(Preset::Random),
        v1::HumanPreset::Unspecified => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_and_unknown_values_are_none() {
        for p in Preset::ALL {
            assert_eq!(preset_from_wire(preset_to_wire(p) as i32), Some(p));
        }
        assert_eq!(preset_from_wire(0), None);
        assert_eq!(preset_from_wire(9), None);
    }
}
