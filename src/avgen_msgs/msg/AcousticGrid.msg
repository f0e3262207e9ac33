# An allocentric map of sound intensity heard by the agent (AV-WaN acoustic map): one cell per
# navigation-grid cell; a cell holds the intensity heard there (first visit writes, later visits
# average 0.5 / 0.5 with the stored value). Same geometry conventions as nav_msgs/OccupancyGrid.

std_msgs/Header header      # stamp: the stamp of the latest audio block written into the grid;
                            # frame_id: the fixed frame of the map, normally "odom" (REP-105)
nav_msgs/MapMetaData info   # resolution [m/cell] = navigation-grid step; origin: pose of cell
                            # (0, 0)'s corner in header.frame_id; width x height cells
float32[] data              # row-major, data[x + y * info.width] as in OccupancyGrid;
                            # intensity = mean square amplitude [linear full scale squared];
                            # NaN marks a cell never visited
