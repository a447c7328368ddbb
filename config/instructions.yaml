# What the participant display shows before each block (hvroc_ros/display). Translate the
# values, keep the keys; one list item is one line on the screen. UTF-8.
human:
  title: Reaching task
  lines:
    - Move the handle (red dot) to the target below each falling block.
    - Reach the target when the block lands, and hold it there.
assisted:
  title: Reaching task with assistance
  lines:
    - The robot now helps you move the handle.
    - Move the handle (red dot) to the target below each falling block.
    - Reach the target when the block lands, and hold it there.
start: Press any key to start.
