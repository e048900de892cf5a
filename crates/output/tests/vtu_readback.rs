//! A VTU written by [`VtuWriter`] reads back through an independent reader (`vtkio`) with the
//! same points, cells and data arrays.

use std::path::Path;

use glam::DVec3;
use snug_output::VtuWriter;
use vtkio::Vtk;
use vtkio::model::{Attribute, CellType, DataSet, VertexNumbers};

/// The values of the data array `name` among `attrs`, as `f64`.
fn array(attrs: &[Attribute], name: &str) -> Vec<f64> {
    let found = attrs.iter().find_map(|a| match a {
        Attribute::DataArray(d) if d.name == name => Some(d.data.clone()),
        _ => None,
    });
    found
        .unwrap_or_else(|| panic!("no data array named {name}"))
        .cast_into::<f64>()
        .unwrap_or_else(|| panic!("{name} is not numeric"))
}

#[test]
fn tet_mesh_reads_back_through_vtkio() {
    // Two tets sharing the face 1 2 3.
    let points = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::Y,
        DVec3::Z,
        DVec3::new(0.7, 0.6, 0.5),
    ];
    let tets = vec![[0u32, 1, 2, 3], [1, 2, 3, 4]];
    let temperature = [0.5, -1.25, 3.0e-7, 1.0 / 3.0, 42.0];
    let displacement: Vec<DVec3> = points
        .iter()
        .map(|p| DVec3::new(p.y, -p.x, 0.125 * p.z))
        .collect();
    let ratio = [1.0, 0.987_654_321_012_345_6];
    let flow = [DVec3::new(1.0, 2.0, 3.0), DVec3::new(-0.1, 1e-12, 7.5)];
    let file = Path::new(env!("CARGO_TARGET_TMPDIR")).join("readback.vtu");
    VtuWriter::new(&points, &tets)
        .point_scalar("temperature", &temperature)
        .point_vector("displacement", &displacement)
        .cell_scalar("volume_ratio", &ratio)
        .cell_vector("flow", &flow)
        .time(0.25)
        .write(&file)
        .expect("valid mesh");

    let vtk = Vtk::import(&file).unwrap_or_else(|e| panic!("vtkio cannot read the VTU: {e:?}"));
    let DataSet::UnstructuredGrid { pieces, .. } = vtk.data else {
        panic!("not an UnstructuredGrid: {:?}", vtk.data);
    };
    assert_eq!(pieces.len(), 1);
    let piece = pieces
        .into_iter()
        .next()
        .expect("one piece")
        .into_loaded_piece_data(None)
        .expect("inline piece");

    assert_eq!(piece.num_points(), points.len());
    let xyz = piece.points.cast_into::<f64>().expect("Float64 points");
    let flat: Vec<f64> = points.iter().flat_map(|p| p.to_array()).collect();
    assert_eq!(xyz, flat);

    assert_eq!(piece.cells.types, vec![CellType::Tetra; tets.len()]);
    let VertexNumbers::XML {
        connectivity,
        offsets,
    } = piece.cells.cell_verts
    else {
        panic!("XML cells expected");
    };
    let expect: Vec<u64> = tets.iter().flatten().map(|&i| u64::from(i)).collect();
    assert_eq!(connectivity, expect);
    assert_eq!(offsets, vec![4, 8]);

    assert_eq!(array(&piece.data.point, "temperature"), temperature);
    let d: Vec<f64> = displacement.iter().flat_map(|v| v.to_array()).collect();
    assert_eq!(array(&piece.data.point, "displacement"), d);
    assert_eq!(array(&piece.data.cell, "volume_ratio"), ratio);
    let f: Vec<f64> = flow.iter().flat_map(|v| v.to_array()).collect();
    assert_eq!(array(&piece.data.cell, "flow"), f);
}
