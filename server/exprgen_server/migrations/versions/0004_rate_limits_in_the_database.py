"""rate limits kept in the database, the same for every process and machine

Revision ID: 0004
Revises: 0003

- raters: rate_tokens, rate_counted_at, the rater's own request bucket (NULL for existing raters: a full one).
- rate_buckets: the buckets per client address (unknown tokens, new sessions), keyed `<budget>:<address>`.
"""

import sqlalchemy as sa
from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('raters') as batch_op:
        batch_op.add_column(sa.Column('rate_tokens', sa.Double(), nullable=True))
        batch_op.add_column(sa.Column('rate_counted_at', sa.Double(), nullable=True))
    op.create_table('rate_buckets',
    sa.Column('key', sa.String(length=120), nullable=False),
    sa.Column('tokens', sa.Double(), nullable=False),
    sa.Column('counted_at', sa.Double(), nullable=False),
    sa.PrimaryKeyConstraint('key')
    )
    op.create_index(op.f('ix_rate_buckets_counted_at'), 'rate_buckets', ['counted_at'], unique=False)


def downgrade() -> None:
    op.drop_index(op.f('ix_rate_buckets_counted_at'), table_name='rate_buckets')
    op.drop_table('rate_buckets')
    with op.batch_alter_table('raters') as batch_op:
        batch_op.drop_column('rate_counted_at')
        batch_op.drop_column('rate_tokens')
