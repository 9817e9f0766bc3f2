"""The user's metadata table (npts_ros.fleet.metadata) and the fleet table's schema."""

from __future__ import annotations

import pytest

from npts_ros.errors import ParameterError
from npts_ros.fleet.metadata import read_metadata
from npts_ros.fleet.row import COLUMNS
from npts_ros.fleet.table import read_table, write_tables


def test_reads_columns_keyed_by_bag_name(tmp_path):
    path = tmp_path / 'm.csv'
    path.write_text('\ufeffbag, vehicle ,weight\nvanA/r1,A,2\nvanB/r2,B,\n\n')
    meta = read_metadata(path)
    assert meta.columns == ('vehicle', 'weight')
    assert meta.of('vanA/r1') == {'meta_vehicle': 'A', 'meta_weight': '2'}
    assert meta.of('unknown') == {'meta_vehicle': None, 'meta_weight': None}
    assert meta.weights('weight', ['vanA/r1', 'vanB/r2']) == {'vanA/r1': 2.0, 'vanB/r2': 1.0}
    assert meta.unknown(['vanA/r1']) == ['vanB/r2']


@pytest.mark.parametrize('text, match', [
    ('name,vehicle\nr1,A\n', "no 'bag' column"),
    ('bag,vehicle\nr1,A\nr1,B\n', "line 3: bag 'r1' is listed twice"),
])
def test_bad_tables_are_named(tmp_path, text, match):
    path = tmp_path / 'm.csv'
    path.write_text(text)
    with pytest.raises(ParameterError, match=match):
        read_metadata(path)


def test_bad_weights_and_columns(tmp_path):
    path = tmp_path / 'm.csv'
    path.write_text('bag,w\nr1,-1\nr2,abc\n')
    meta = read_metadata(path)
    with pytest.raises(ParameterError, match=r"bag r1: weight column 'w' holds '-1'"):
        meta.weights('w', ['r1'])
    with pytest.raises(ParameterError, match="--fit-by 'vehicle' is not a column"):
        meta.check_column('vehicle', '--fit-by')
    with pytest.raises(ParameterError, match='cannot read it'):
        read_metadata(tmp_path / 'missing.csv')


def test_table_round_trips_with_units_in_the_schema(tmp_path):
    import pyarrow.parquet as pq
    rows = [{c.name: None for c in COLUMNS} | {'name': 'a', 'status': 'failed',
                                               'neonate_a_w_m_s2': float('nan')},
            {c.name: None for c in COLUMNS} | {'name': 'b', 'status': 'ok', 'samples': 5,
                                               'neonate_a_w_m_s2': 0.25, 'complete': True,
                                               'meta_vehicle': 'A'}]
    parquet, csv = write_tables(tmp_path, rows, metadata_columns=['meta_vehicle'])
    back = read_table(parquet)
    assert [r['name'] for r in back] == ['a', 'b']
    assert back[0]['neonate_a_w_m_s2'] is None                   # NaN is missing
    assert back[1]['neonate_a_w_m_s2'] == 0.25 and back[1]['samples'] == 5
    assert back[1]['meta_vehicle'] == 'A'
    schema = pq.read_schema(parquet)
    for column in COLUMNS:
        assert schema.field(column.name).metadata[b'unit'] == column.unit.encode()
    units = {c.name: c.unit for c in COLUMNS}
    assert units['neonate_vdv_m_s1_75'] == 'm/s^1.75' and units['duration_s'] == 's'
    header = csv.read_text().splitlines()[0].split(',')
    assert header == [c.name for c in COLUMNS] + ['meta_vehicle']
