"""rater position on the rater row, session expiry, per-rater order seed, duplicate human images

Revision ID: 0002
Revises: 0001

- raters: where the rater stands (open_assignment_id, open_answered, stimuli_done, checks_done,
  checks_failed) computed from their assignments, responses and check outcomes; last_seen_at (their latest
  answer, check or claim, else their start); order_seed drawn at random, replacing the stored stimulus_order
  list.
- studies: session_timeout_minutes, 60 for existing studies.
- human_images: pixel_sha256 from the stored image, unique per study. Where a study already holds the same
  picture twice, the later copies keep NULL (stored before the check existed; nothing is deleted).
"""

import io
import random

import sqlalchemy as sa
from alembic import op
from PIL import Image

from exprgen_server.uploads import pixel_digest

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    connection = op.get_bind()
    with op.batch_alter_table('studies') as batch_op:
        batch_op.add_column(sa.Column('session_timeout_minutes', sa.Integer(), nullable=False, server_default='60'))

    with op.batch_alter_table('human_images') as batch_op:
        batch_op.add_column(sa.Column('pixel_sha256', sa.String(length=64), nullable=True))
    seen = set()
    rows = connection.execute(sa.text(
        'SELECT h.id, h.study_id, i.data FROM human_images h JOIN images i ON i.id = h.image_id ORDER BY h.id'))
    for human_id, study_id, data in rows.all():
        with Image.open(io.BytesIO(data)) as image:
            digest = pixel_digest(image)
        if (study_id, digest) not in seen:
            seen.add((study_id, digest))
            connection.execute(sa.text('UPDATE human_images SET pixel_sha256 = :d WHERE id = :id'),
                               {'d': digest, 'id': human_id})
    with op.batch_alter_table('human_images') as batch_op:
        batch_op.create_unique_constraint('uq_human_images_study_id_pixel_sha256', ['study_id', 'pixel_sha256'])

    with op.batch_alter_table('raters') as batch_op:
        batch_op.add_column(sa.Column('order_seed', sa.BigInteger(), nullable=False, server_default='1'))
        batch_op.add_column(sa.Column('open_assignment_id', sa.Integer(), nullable=True))
        for name in ('open_answered', 'stimuli_done', 'checks_done', 'checks_failed'):
            batch_op.add_column(sa.Column(name, sa.Integer(), nullable=False, server_default='0'))
        batch_op.add_column(sa.Column('last_seen_at', sa.DateTime(timezone=True), nullable=True))
    draw = random.SystemRandom()
    for (rater_id,) in connection.execute(sa.text('SELECT id FROM raters')).all():
        seed = draw.randrange(1, 1 << 61)  # as ratings.draw_order_seed
        connection.execute(sa.text('UPDATE raters SET order_seed = :s WHERE id = :id'), {'s': seed, 'id': rater_id})
    connection.execute(sa.text('''
        UPDATE raters SET
          stimuli_done = (SELECT count(*) FROM assignments a
                          WHERE a.rater_id = raters.id AND a.completed_at IS NOT NULL),
          open_assignment_id = (SELECT a.id FROM assignments a
                                WHERE a.rater_id = raters.id AND a.completed_at IS NULL),
          checks_done = (SELECT count(*) FROM attention_check_outcomes o WHERE o.rater_id = raters.id),
          checks_failed = (SELECT count(*) FROM attention_check_outcomes o
                           WHERE o.rater_id = raters.id AND NOT o.passed),
          last_seen_at = started_at'''))
    # Their latest answer, check or claim, whichever came last.
    for activity in ('SELECT max(answered_at) FROM responses WHERE rater_id = raters.id',
                     'SELECT max(answered_at) FROM attention_check_outcomes WHERE rater_id = raters.id',
                     'SELECT max(assigned_at) FROM assignments WHERE rater_id = raters.id'):
        connection.execute(sa.text(f'UPDATE raters SET last_seen_at = ({activity}) '
                                   f'WHERE ({activity}) > last_seen_at'))
    connection.execute(sa.text('''
        UPDATE raters SET open_answered = (SELECT count(*) FROM responses r
                                           WHERE r.assignment_id = raters.open_assignment_id)
        WHERE open_assignment_id IS NOT NULL'''))
    with op.batch_alter_table('raters') as batch_op:
        batch_op.alter_column('last_seen_at', existing_type=sa.DateTime(timezone=True), nullable=False)
        batch_op.drop_column('stimulus_order')
        batch_op.create_index('ix_raters_study_status_seen', ['study_id', 'status', 'last_seen_at'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('raters') as batch_op:
        batch_op.drop_index('ix_raters_study_status_seen')
        batch_op.add_column(sa.Column('stimulus_order', sa.JSON(), nullable=False, server_default='[]'))
        for name in ('order_seed', 'open_assignment_id', 'open_answered', 'stimuli_done', 'checks_done',
                     'checks_failed', 'last_seen_at'):
            batch_op.drop_column(name)
    with op.batch_alter_table('human_images') as batch_op:
        batch_op.drop_constraint('uq_human_images_study_id_pixel_sha256', type_='unique')
        batch_op.drop_column('pixel_sha256')
    with op.batch_alter_table('studies') as batch_op:
        batch_op.drop_column('session_timeout_minutes')
