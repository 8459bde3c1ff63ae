"""LED layouts and blink codes in the uvdar_core formats."""

from __future__ import annotations

import numpy as np
import pytest

from uvdar.markers import CodeBook, CodeSet, load_codes, load_layout


def test_real_layouts(uvdar_data):
    quad = load_layout(uvdar_data / "quadrotor.txt")
    assert len(quad) == 8 and len(quad.signals) == 1
    np.testing.assert_allclose(quad.position[0], [0.173241, 0.173241, 0.0])
    np.testing.assert_allclose(quad.direction[1], [0.0, 1.0, 0.0], atol=1e-9)  # yaw 90 deg
    assert len(load_layout(uvdar_data / "quadrotor_twosided.txt").signals) == 2
    four = load_layout(uvdar_data / "quadrotor_foursided_px4_motor_aligned.txt")
    assert len(four.signals) == 4
    np.testing.assert_array_equal(four.signal_index[:2], [2, 2])


def test_real_code_files(uvdar_data):
    manchester = load_codes(uvdar_data / "manchesterPropeties.txt")
    assert len(manchester) == 28 and all(len(b) == 18 for b in manchester.bits)
    assert len(load_codes(uvdar_data / "TBS-L14-P0.500000-HD3-NO3-NZ3-N21.txt")) == 21
    freq = load_codes(uvdar_data / "frequencies_2020.txt")
    np.testing.assert_allclose(freq.frequency, [15, 10, 6, 30])


def test_bit_sequence_states():
    codes = CodeSet(bits=(np.array([0, 1, 1]), np.array([1, 0])), bit_rate=10.0)
    t = np.arange(6) / 10.0 + 0.01
    np.testing.assert_array_equal(codes.is_on(0, t), [0, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(codes.is_on(1, t), [1, 0, 1, 0, 1, 0])


def test_frequency_states():
    codes = CodeSet(frequency=np.array([10.0]))
    np.testing.assert_array_equal(codes.is_on(0, [0.0, 0.04, 0.06, 0.1]), [1, 1, 0, 1])


def test_code_book_targets():
    codes = load_codes()
    book = CodeBook(codes, signals_per_target=2)
    assert book.n_targets == 14
    assert book.active_target == 13 and book.predator_target == 12
    np.testing.assert_array_equal(book.code_indices(3), [6, 7])
    np.testing.assert_array_equal(book.target_of([6, 7, 8]), [3, 3, 4])
    assert 13 not in book.identities and 0 in book.identities


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty code file"),
        ("0,1,2\n", "bits must be 0 or 1"),
        ("0,1\n15Hz\n", "mixes"),
        ("zz\n", "expected '0,1,...'"),
        ("0Hz\n", "positive"),
    ],
)
def test_bad_code_files(tmp_path, text, match):
    p = tmp_path / "codes.txt"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_codes(p)


def test_bad_layout_names_line(tmp_path):
    p = tmp_path / "layout.txt"
    p.write_text("# X Y Z Type Pitch Yaw signal_id\n0 0 0 0 0 0\n")
    with pytest.raises(ValueError, match=r"layout.txt:2: expected 7 fields"):
        load_layout(p)


def test_generated_codes_keep_their_distance_and_runs():
    from uvdar.markers import _max_cyclic_run, generate_codes

    codes = generate_codes(102, length=20, min_distance=3, max_run=3, seed=0)
    assert len(codes) == 102
    table = np.stack(codes.bits)
    rotations = np.stack([np.roll(table, k, axis=1) for k in range(20)], axis=1)  # (code, shift, bit)
    for i, c in enumerate(table):
        d = (rotations != c).sum(axis=2)  # (code, shift)
        d[i, 0] = 99  # itself, unshifted
        assert d.min() >= 3
        assert _max_cyclic_run(c) <= 3 and c.sum() == 10
    assert np.array_equal(np.stack(generate_codes(102, seed=0).bits), table)  # seeded
    with pytest.raises(ValueError, match="allow longer codes"):
        generate_codes(50, length=8, attempts=2000)
