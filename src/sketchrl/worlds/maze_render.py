"""Pictures of one maze copy: text (ansi) and RGB tiles, glyphs and colours from the world file."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sketchrl.worlds.maze import MazeWorld


def tile_grid(world: MazeWorld, i: int) -> np.ndarray:
    """(W, H) array of tile names (see ``maze.TILES``) of copy ``i``; index [x, y], y up."""
    from sketchrl.worlds.maze import LOCKED_DOOR, OPEN_DOOR, WALL

    board = world.board(i)
    tiles = np.full(board.shape, "floor", dtype=object)
    s = world.config.room_size
    gx, gy = (int(v) for v in world.goal_room[i])
    tiles[s * gx + 1:s * (gx + 1), s * gy + 1:s * (gy + 1)] = "goal"
    tiles[board == WALL] = "wall"
    tiles[board == LOCKED_DOOR] = "locked_door"
    tiles[board == OPEN_DOOR] = "open_door"
    for x, y, _ in world.keys(i):
        tiles[x, y] = "key"
    tiles[int(world.pos[i, 0]), int(world.pos[i, 1])] = "agent"
    return tiles


def maze_ansi(world: MazeWorld, i: int) -> str:
    """Rows top (largest y) first, two characters per cell, then a legend and the state."""
    glyphs = world.config.glyphs
    tiles = tile_grid(world, i)
    lines = ["".join(glyphs[t] * 2 for t in tiles[:, y]) for y in range(tiles.shape[1] - 1, -1, -1)]
    legend = "  ".join(f"{glyphs[t] * 2} {t.replace('_', ' ')}" for t in ("agent", "key", "locked_door",
                                                                       "open_door", "goal", "wall"))
    x, y = (int(v) for v in world.pos[i])
    lines.append(legend)
    lines.append(f"agent ({x}, {y}) in room {world.room_of(x, y)}   start room "
                 f"{tuple(int(v) for v in world.start_room[i])}   goal room "
                 f"{tuple(int(v) for v in world.goal_room[i])}   keys left {len(world.keys(i))}")
    return "\n".join(lines)


def maze_rgb(world: MazeWorld, i: int, tile_px: int = 8) -> np.ndarray:
    """(H * tile_px, W * tile_px, 3) uint8 picture, top row = largest y."""
    colours = world.config.colours
    tiles = tile_grid(world, i)
    palette = {t: np.array(c, np.uint8) for t, c in colours.items()}
    image = np.stack([[palette[t] for t in col] for col in tiles])  # (W, H, 3)
    image = image.transpose(1, 0, 2)[::-1]  # (H, W, 3), y up
    return np.ascontiguousarray(np.repeat(np.repeat(image, tile_px, axis=0), tile_px, axis=1))
