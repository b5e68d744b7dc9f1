import pytest
import torch

from flashtex.render.sheet import combine_grid, split_grid


def test_split_is_row_major_and_combine_inverts_it():
    sheet = torch.zeros(1, 4, 6, 1)
    sheet[0, :2, :3], sheet[0, :2, 3:], sheet[0, 2:, :3], sheet[0, 2:, 3:] = 1, 2, 3, 4
    tiles = split_grid(sheet)
    assert tiles.shape == (4, 2, 3, 1)
    assert tiles.flatten(1).mean(1).tolist() == [1, 2, 3, 4]
    assert torch.equal(combine_grid(tiles), sheet)


def test_batches_of_sheets_and_other_grids():
    sheets = torch.rand(2, 6, 9, 3)
    tiles = split_grid(sheets, 3, 3)
    assert tiles.shape == (18, 2, 3, 3)
    assert torch.equal(tiles[9], sheets[1, :2, :3])
    assert torch.equal(combine_grid(tiles, 3, 3), sheets)


def test_clear_errors():
    with pytest.raises(ValueError, match=r"a 5x8 \(HxW\) image does not split into 2 x 2 equal tiles"):
        split_grid(torch.zeros(1, 5, 8, 3))
    with pytest.raises(ValueError, match="needs a batch that is a multiple of 4 images. Got 3"):
        combine_grid(torch.zeros(3, 4, 4, 3))
    with pytest.raises(ValueError, match=r"tiles must have shape \(B, H, W, C\)"):
        combine_grid(torch.zeros(4, 4, 3))
    with pytest.raises(ValueError, match="rows and cols must be >= 1"):
        split_grid(torch.zeros(1, 4, 4, 3), 0, 2)
