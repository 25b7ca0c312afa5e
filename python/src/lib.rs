//! `tandem._native`: the Rust crates behind the `tandem` Python package.
//!
//! Every rule stays in `tandem-env` and `tandem-models`; this module only
//! moves data between them and NumPy arrays. The Python side (`tandem/`)
//! wraps these classes as Gymnasium environments, the planner and model
//! loaders, and builds the gRPC client's messages from the descriptor set.

mod assist;
mod error;
mod grid;
mod models;
mod render;
mod vector;

use pyo3::prelude::*;
use pyo3::types::PyBytes;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<grid::Grid>()?;
    m.add_class::<vector::VecGrid>()?;
    m.add_class::<assist::Assist>()?;
    m.add_class::<models::NativePolicy>()?;
    m.add_function(wrap_pyfunction!(grid::plan, m)?)?;
    m.add_function(wrap_pyfunction!(grid::feature_len, m)?)?;
    m.add_function(wrap_pyfunction!(models::read_checkpoint, m)?)?;
    m.add_function(wrap_pyfunction!(render::cell_kinds, m)?)?;
    m.add("Z1_LEN", tandem_env::Z1_LEN)?;
    // The compiled protos, from which `tandem.v1` builds its messages and
    // stubs (the servers reflect the same set).
    m.add(
        "FILE_DESCRIPTOR_SET",
        PyBytes::new(m.py(), tandem_proto::FILE_DESCRIPTOR_SET),
    )?;
    Ok(())
}
