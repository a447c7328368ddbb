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
# Between blocks (hvroc_ros/display/break_screen.py): shown while the next block is prepared,
# while the participant answers the questionnaires of the block just done, and at the end.
break:
  title: Break
  prepare:
    - Well done. Please rest for a moment.
    - The next block is being prepared; the experimenter will tell you when it starts.
  questionnaires:
    - Please answer the questionnaires about the block you have just done.
    - The experimenter hands them to you. Take your time.
  end:
    - The study is over. Thank you for taking part.
